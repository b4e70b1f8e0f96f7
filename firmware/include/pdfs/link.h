/*
 * Device-side link: numbers outgoing frames (one seq counter, every frame), encodes them and
 * queues them whole into the UART TX ring, or drops them whole and counts the drop. Only the
 * main loop sends (no locking needed). Incoming bytes go through a frame decoder whose
 * sequence gaps are counted as lost host frames.
 */
#ifndef PDFS_LINK_H
#define PDFS_LINK_H

#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>

#include "pdfs/frame.h"

#ifdef __cplusplus
extern "C" {
#endif

typedef struct {
    uint8_t tx_seq;
    uint32_t tx_frames;
    uint32_t tx_dropped;   /* frames dropped for lack of TX space (or of a sample slot) */
    pdfs_frame_decoder_t rx;
    bool rx_seq_valid;
    uint8_t rx_next_seq;
    uint32_t rx_lost;      /* host frames missing by sequence gaps */
} pdfs_link_t;

void pdfs_link_init(pdfs_link_t *l);
/* Queue a lone 0x00 delimiter (sent once at every boot, before the BOOT event: it ends any
 * frame a reset tore, so the host's decoder drops the torn bytes as one error and decodes
 * what follows intact; protocol.md, Framing). 0, or PDFS_E_NOSPACE. Takes no seq. */
int pdfs_link_send_delimiter(pdfs_link_t *l);
/* Encode and queue one frame. 0, or PDFS_E_NOSPACE (dropped, counted). */
int pdfs_link_send(pdfs_link_t *l, uint8_t type, const uint8_t *payload, size_t len);
/* Count a frame that never reached the TX path (e.g. a sample the main loop was too late
 * for) as dropped. */
void pdfs_link_count_drop(pdfs_link_t *l);
/* tx_dropped saturated to u16, for TELEMETRY. */
uint16_t pdfs_link_dropped_u16(const pdfs_link_t *l);
/* Feed one received byte; returns 1 with *out for a valid frame (and accounts its seq). */
int pdfs_link_feed(pdfs_link_t *l, uint8_t byte, pdfs_frame_t *out);

#ifdef __cplusplus
}
#endif
#endif /* PDFS_LINK_H */
