/*
 * USART1 at HAL_UART_BAUD, 8N1, both directions interrupt driven (hal.h):
 * RXNE -> RX ring (a byte that finds the ring full, or a hardware overrun, is counted as
 * lost); TXE -> next byte of the TX ring, TXE interrupt off when the ring is empty.
 * hal_uart_write takes whole frames only. Single producer / single consumer per ring:
 * indices are written by one side each, so no lock beyond the TXEIE enable.
 *
 * Starting TX: on silicon, setting TXEIE while TXE is set raises the interrupt at once.
 * QEMU's USART (netduinoplus2) never raises TXE: only RXNE interrupts. So a write also sets
 * the USART1 interrupt pending in the NVIC (harmless on silicon: the handler finds TXE and
 * sends), and the handler sends while TXE stays set (on silicon: the first byte goes
 * straight to the shift register, so up to two bytes per interrupt; under QEMU, whose
 * TXE always reads 1, the whole ring at once).
 */
#include <stdint.h>

#include "board.h"
#include "hal/hal.h"
#include "stm32f411_regs.h"

PDFS_STATIC_ASSERT((HAL_UART_RX_RING & (HAL_UART_RX_RING - 1u)) == 0u, "RX ring: power of two");
PDFS_STATIC_ASSERT((HAL_UART_TX_RING & (HAL_UART_TX_RING - 1u)) == 0u, "TX ring: power of two");

static uint8_t g_rx[HAL_UART_RX_RING];
static uint8_t g_tx[HAL_UART_TX_RING];
static volatile uint32_t g_rx_head, g_rx_tail; /* head: ISR writes, tail: main reads */
static volatile uint32_t g_tx_head, g_tx_tail; /* head: main writes, tail: ISR reads */
static volatile uint32_t g_rx_lost;

void board_uart_init(void)
{
    RCC_APB2ENR |= RCC_APB2ENR_USART1;
    USART_CR1 = 0;
    /* oversampling 16: USARTDIV = f / (16 baud); BRR = mantissa << 4 | fraction (19.3.4),
     * f = PCLK2 as the clock tree runs (board.h), rounded: 100 MHz / 115200 = 868.06 -> 868
     * (0x364, error 0.006 %); on the HSI fallback 16 MHz / 115200 = 138.9 -> 139 (0.08 %) */
    USART_BRR = (board_clocks()->pclk2_hz + HAL_UART_BAUD / 2u) / HAL_UART_BAUD;
    USART_CR2 = 0;
    USART_CR3 = 0;
    g_rx_head = g_rx_tail = g_tx_head = g_tx_tail = 0;
    g_rx_lost = 0;
    USART_CR1 = USART_CR1_UE | USART_CR1_TE | USART_CR1_RE | USART_CR1_RXNEIE;
}

void USART1_IRQHandler(void)
{
    const uint32_t sr = USART_SR;
    if (sr & (USART_SR_RXNE | USART_SR_ORE | USART_SR_FE | USART_SR_NF | USART_SR_PE)) {
        const uint8_t b = (uint8_t)USART_DR; /* reading SR then DR clears the error flags */
        if (sr & USART_SR_ORE) {
            g_rx_lost++; /* at least one byte was overwritten in the shift register */
        }
        if (sr & USART_SR_RXNE) {
            const uint32_t head = g_rx_head;
            if (head - g_rx_tail < HAL_UART_RX_RING) {
                g_rx[head & (HAL_UART_RX_RING - 1u)] = b;
                g_rx_head = head + 1u;
            } else {
                g_rx_lost++;
            }
        }
    }
    /* bounded: at most one ring's worth per interrupt, whatever TXE reads */
    for (uint32_t n = 0; n < HAL_UART_TX_RING && (USART_CR1 & USART_CR1_TXEIE) && (USART_SR & USART_SR_TXE); n++) {
        const uint32_t tail = g_tx_tail;
        if (tail != g_tx_head) {
            USART_DR = g_tx[tail & (HAL_UART_TX_RING - 1u)];
            g_tx_tail = tail + 1u;
        } else {
            USART_CR1 &= ~USART_CR1_TXEIE;
        }
    }
}

size_t hal_uart_read(uint8_t *buf, size_t max)
{
    size_t n = 0;
    uint32_t tail = g_rx_tail;
    const uint32_t head = g_rx_head;
    while (n < max && tail != head) {
        buf[n++] = g_rx[tail & (HAL_UART_RX_RING - 1u)];
        tail++;
    }
    g_rx_tail = tail;
    return n;
}

size_t hal_uart_tx_free(void)
{
    return HAL_UART_TX_RING - (g_tx_head - g_tx_tail);
}

size_t hal_uart_tx_pending(void)
{
    const size_t queued = g_tx_head - g_tx_tail;
    return queued + ((USART_SR & USART_SR_TC) ? 0u : 1u);
}

int hal_uart_write(const uint8_t *buf, size_t n)
{
    if (n > hal_uart_tx_free()) {
        return PDFS_E_NOSPACE;
    }
    uint32_t head = g_tx_head;
    for (size_t i = 0; i < n; i++) {
        g_tx[head & (HAL_UART_TX_RING - 1u)] = buf[i];
        head++;
    }
    g_tx_head = head; /* publish after the bytes */
    const uint32_t irq = hal_irq_save();
    USART_CR1 |= USART_CR1_TXEIE;
    NVIC_ISPR(IRQN_USART1 / 32u) = 1u << (IRQN_USART1 % 32u); /* start TX under QEMU too */
    hal_irq_restore(irq);
    return 0;
}

uint32_t hal_uart_rx_lost(void)
{
    return g_rx_lost;
}
