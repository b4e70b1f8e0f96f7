/* Device-side link: whole-frame TX with drop counting, RX seq accounting; see pdfs/link.h. */
#include "pdfs/link.h"

#include <string.h>

#include "hal/hal.h"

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

int pdfs_link_send(pdfs_link_t *l, uint8_t type, const uint8_t *payload, size_t len)
{
    uint8_t wire[PDFS_FRAME_MAX_WIRE];
    const size_t n = pdfs_frame_encode(type, l->tx_seq, payload, len, wire, sizeof wire);
    if (n == 0u) {
        return PDFS_E_ARG;
    }
    /* a dropped frame does not consume a seq: seq gaps at the host are link losses only,
     * drops are reported by tx_dropped */
    if (hal_uart_write(wire, n) != 0) {
        pdfs_link_count_drop(l);
        return PDFS_E_NOSPACE;
    }
    l->tx_seq++;
    l->tx_frames++;
    return 0;
}

void pdfs_link_count_drop(pdfs_link_t *l)
{
    if (l->tx_dropped != 0xFFFFFFFFu) {
        l->tx_dropped++;
    }
}

uint16_t pdfs_link_dropped_u16(const pdfs_link_t *l)
{
    return (uint16_t)(l->tx_dropped > 0xFFFFu ? 0xFFFFu : l->tx_dropped);
}

int pdfs_link_feed(pdfs_link_t *l, uint8_t byte, pdfs_frame_t *out)
{
    const int rc = pdfs_frame_feed(&l->rx, byte, out);
    if (rc == 1) {
        if (l->rx_seq_valid && out->seq != l->rx_next_seq) {
            l->rx_lost += (uint8_t)(out->seq - l->rx_next_seq);
        }
        l->rx_seq_valid = true;
        l->rx_next_seq = (uint8_t)(out->seq + 1u);
    }
    return rc;
}
