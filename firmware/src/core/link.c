/* Device-side link: whole-frame TX with per-kind drop counting, RX seq accounting; see
 * pdfs/link.h. */
#include "pdfs/link.h"

#include <string.h>

#include "hal/hal.h"
#include "pdfs/proto.h"

void pdfs_link_init(pdfs_link_t *l)
{
    memset(l, 0, sizeof *l);
    pdfs_frame_decoder_init(&l->rx);
}

int pdfs_link_send_delimiter(pdfs_link_t *l)
{
    (void)l;
    static const uint8_t delimiter = 0u;
    return hal_uart_write(&delimiter, 1u) != 0 ? PDFS_E_NOSPACE : 0;
}

pdfs_link_tx_kind_t pdfs_link_kind(uint8_t type)
{
    switch (type) {
    case PDFS_MSG_EVENT:
        return PDFS_LINK_TX_EVENT;
    case PDFS_MSG_CYCLE:
        return PDFS_LINK_TX_CYCLE;
    case PDFS_MSG_TELEMETRY:
        return PDFS_LINK_TX_TELEMETRY;
    default:
        return PDFS_LINK_TX_REPLY;
    }
}

int pdfs_link_send(pdfs_link_t *l, uint8_t type, const uint8_t *payload, size_t len)
{
    uint8_t wire[PDFS_FRAME_MAX_WIRE];
    const size_t n = pdfs_frame_encode(type, l->tx_seq, payload, len, wire, sizeof wire);
    if (n == 0u) {
        return PDFS_E_ARG;
    }
    /* a dropped frame does not consume a seq: seq gaps at the host are link losses only,
     * drops are reported by the per-kind counters */
    if (hal_uart_write(wire, n) != 0) {
        pdfs_link_count_drop(l, pdfs_link_kind(type));
        return PDFS_E_NOSPACE;
    }
    l->tx_seq++;
    l->tx_frames++;
    return 0;
}

void pdfs_link_count_drop(pdfs_link_t *l, pdfs_link_tx_kind_t kind)
{
    if ((unsigned)kind < PDFS_LINK_TX_KINDS && l->tx_dropped[kind] != 0xFFFFFFFFu) {
        l->tx_dropped[kind]++;
    }
}

uint16_t pdfs_link_dropped_u16(const pdfs_link_t *l, pdfs_link_tx_kind_t kind)
{
    if ((unsigned)kind >= PDFS_LINK_TX_KINDS) {
        return 0;
    }
    return (uint16_t)(l->tx_dropped[kind] > 0xFFFFu ? 0xFFFFu : l->tx_dropped[kind]);
}

int pdfs_link_feed(pdfs_link_t *l, uint8_t byte, pdfs_frame_t *out)
{
    const int rc = pdfs_frame_feed(&l->rx, byte, out);
    if (rc == 1) {
        const uint8_t ahead = (uint8_t)(out->seq - l->rx_next_seq);
        if (!l->rx_seq_valid || ahead == 0u) {
            l->rx_next_seq = (uint8_t)(out->seq + 1u);
        } else if (ahead >= 256u - PDFS_LINK_SEQ_BEHIND) {
            l->rx_seq_behind++; /* a retry (or a reused seq): the expectation stays */
        } else {
            l->rx_seq_gaps += ahead;
            l->rx_next_seq = (uint8_t)(out->seq + 1u);
        }
        l->rx_seq_valid = true;
    }
    return rc;
}
