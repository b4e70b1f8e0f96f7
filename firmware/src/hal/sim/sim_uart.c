/*
 * Simulated UART at HAL_UART_BAUD, 8N1 (10 bit times per byte), full duplex.
 *
 *   host --pdfs_sim_uart_rx--> [line FIFO, 256 B] --1 byte per 10 bit times--> RX interrupt
 *        --> [board RX ring, HAL_UART_RX_RING] --hal_uart_read--> firmware
 *   firmware --hal_uart_write (whole or nothing)--> [board TX ring, HAL_UART_TX_RING]
 *        --TX shifter, 1 byte per 10 bit times--> [host FIFO, 64 KiB] --pdfs_sim_uart_tx--> host
 *
 * A full board RX ring loses the byte (counted, as an overrun); a full host FIFO (the
 * emulator not reading) loses bytes too (counted by pdfs_sim_uart_tx_overflow).
 */
#include <string.h>

#include "hal/hal.h"
#include "sim_internal.h"

#define LINE_RX_CAP 256u
#define HOST_TX_CAP 65536u
#define NEVER UINT64_MAX

typedef struct {
    uint8_t *buf;
    uint32_t cap, head, count;
} fifo_t;

static uint8_t line_rx_buf[LINE_RX_CAP];
static uint8_t host_tx_buf[HOST_TX_CAP];
static uint8_t rx_ring_buf[HAL_UART_RX_RING];
static uint8_t tx_ring_buf[HAL_UART_TX_RING];

static fifo_t line_rx = {line_rx_buf, LINE_RX_CAP, 0, 0};
static fifo_t host_tx = {host_tx_buf, HOST_TX_CAP, 0, 0};
static fifo_t rx_ring = {rx_ring_buf, HAL_UART_RX_RING, 0, 0};
static fifo_t tx_ring = {tx_ring_buf, HAL_UART_TX_RING, 0, 0};

static uint64_t rx_done_ns = NEVER; /* the byte on the RX wire completes at */
static uint64_t tx_done_ns = NEVER; /* the byte in the TX shifter completes at */
static uint8_t tx_shift;
static uint32_t rx_lost, host_overflow;

static bool fifo_put(fifo_t *f, uint8_t b)
{
    if (f->count == f->cap) {
        return false;
    }
    f->buf[(f->head + f->count) % f->cap] = b;
    f->count++;
    return true;
}

static uint8_t fifo_get(fifo_t *f)
{
    const uint8_t b = f->buf[f->head];
    f->head = (f->head + 1u) % f->cap;
    f->count--;
    return b;
}

static void fifo_clear(fifo_t *f)
{
    f->head = 0;
    f->count = 0;
}

uint64_t sim_uart_byte_ns(void)
{
    return (10ull * 1000000000ull + HAL_UART_BAUD / 2u) / HAL_UART_BAUD;
}

void sim_uart_reset_board_side(void)
{
    fifo_clear(&rx_ring);
    fifo_clear(&tx_ring);
    tx_done_ns = NEVER;
    rx_lost = 0;
    /* a byte half-way on the RX wire still arrives: the line belongs to the host */
}

void sim_uart_reset_all(void)
{
    sim_uart_reset_board_side();
    fifo_clear(&line_rx);
    fifo_clear(&host_tx);
    rx_done_ns = NEVER;
    host_overflow = 0;
}

uint64_t sim_uart_next_event_ns(void)
{
    return rx_done_ns < tx_done_ns ? rx_done_ns : tx_done_ns;
}

static void tx_start_if_idle(uint64_t at_ns)
{
    if (tx_done_ns == NEVER && tx_ring.count > 0u) {
        tx_shift = fifo_get(&tx_ring);
        tx_done_ns = at_ns + sim_uart_byte_ns();
    }
}

void sim_uart_run_until(uint64_t now_ns)
{
    while (rx_done_ns <= now_ns) {
        const uint64_t t = rx_done_ns;
        const uint8_t b = fifo_get(&line_rx);
        if (!fifo_put(&rx_ring, b)) {
            rx_lost++; /* RX interrupt found the ring full */
        }
        rx_done_ns = line_rx.count > 0u ? t + sim_uart_byte_ns() : NEVER;
    }
    while (tx_done_ns <= now_ns) {
        const uint64_t t = tx_done_ns;
        if (!fifo_put(&host_tx, tx_shift)) {
            host_overflow++;
        }
        tx_done_ns = NEVER;
        tx_start_if_idle(t);
    }
    tx_start_if_idle(now_ns);
}

/* ---- hal.h --------------------------------------------------------------------------- */

size_t hal_uart_read(uint8_t *buf, size_t max)
{
    size_t n = 0;
    while (n < max && rx_ring.count > 0u) {
        buf[n++] = fifo_get(&rx_ring);
    }
    return n;
}

int hal_uart_write(const uint8_t *buf, size_t n)
{
    if (n > tx_ring.cap - tx_ring.count) {
        return PDFS_E_NOSPACE;
    }
    for (size_t i = 0; i < n; i++) {
        (void)fifo_put(&tx_ring, buf[i]);
    }
    tx_start_if_idle(sim_clock_now_ns());
    return 0;
}

size_t hal_uart_tx_free(void)
{
    return tx_ring.cap - tx_ring.count;
}

size_t hal_uart_tx_pending(void)
{
    return tx_ring.count + (tx_done_ns != NEVER ? 1u : 0u);
}

uint32_t hal_uart_rx_lost(void)
{
    return rx_lost;
}

/* ---- sim_api.h ----------------------------------------------------------------------- */

size_t pdfs_sim_uart_rx(const uint8_t *buf, size_t n)
{
    size_t i = 0;
    while (i < n && fifo_put(&line_rx, buf[i])) {
        i++;
    }
    if (i > 0u && rx_done_ns == NEVER) {
        rx_done_ns = sim_clock_now_ns() + sim_uart_byte_ns();
    }
    return i;
}

size_t pdfs_sim_uart_tx(uint8_t *buf, size_t max)
{
    size_t n = 0;
    while (n < max && host_tx.count > 0u) {
        buf[n++] = fifo_get(&host_tx);
    }
    return n;
}

uint32_t pdfs_sim_uart_baud(void)
{
    return HAL_UART_BAUD;
}

uint32_t pdfs_sim_uart_tx_overflow(void)
{
    return host_overflow;
}

uint32_t pdfs_sim_uart_rx_lost(void)
{
    return rx_lost;
}
