/*
 * Device-side link: numbers outgoing frames (one seq counter, every frame), encodes them and
 * queues them whole into the UART TX ring, or drops them whole and counts the drop by kind
 * (replies, events, CYCLE, TELEMETRY: protocol.md "Counters"). Only the main loop sends (no
 * locking needed). Incoming bytes go through a frame decoder; the host's sequence numbers
 * are accounted: gaps (lost host frames) and frames at most PDFS_LINK_SEQ_BEHIND behind the
 * next expected seq (retries, protocol.md "Retries"), which do not move the expectation.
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

/* a host seq this many or fewer behind the next expected one is a repeat, not a gap */
#define PDFS_LINK_SEQ_BEHIND 8u

/* what a transmitted frame is, for the drop counters */
typedef enum {
    PDFS_LINK_TX_REPLY = 0, /* ACK, NACK, INFO, PARAM_VALUE */
    PDFS_LINK_TX_EVENT = 1,
    PDFS_LINK_TX_CYCLE = 2,
    PDFS_LINK_TX_TELEMETRY = 3,
    PDFS_LINK_TX_KINDS = 4,
} pdfs_link_tx_kind_t;

typedef struct {
    uint8_t tx_seq;
    uint32_t tx_frames;
    /* frames dropped for lack of TX space, or queued by an interrupt and never sent (a
     * full event or CYCLE queue, a telemetry sample the main loop was too late for), per
     * kind; saturating */
    uint32_t tx_dropped[PDFS_LINK_TX_KINDS];
    pdfs_frame_decoder_t rx;
    bool rx_seq_valid;
    uint8_t rx_next_seq;
    uint32_t rx_seq_gaps;   /* host frames missing by sequence gaps */
    uint32_t rx_seq_behind; /* host frames whose seq was 1..PDFS_LINK_SEQ_BEHIND behind */
} pdfs_link_t;

void pdfs_link_init(pdfs_link_t *l);
/* Queue a lone 0x00 delimiter (sent once at every boot, before the BOOT event: it ends any
 * frame a reset tore, so the host's decoder drops the torn bytes as one error and decodes
 * what follows intact; protocol.md, Framing). 0, or PDFS_E_NOSPACE. Takes no seq. */
int pdfs_link_send_delimiter(pdfs_link_t *l);
/* Encode and queue one frame. 0, or PDFS_E_NOSPACE (dropped, counted under the type's
 * kind), or PDFS_E_ARG (payload too long: an own bug). */
int pdfs_link_send(pdfs_link_t *l, uint8_t type, const uint8_t *payload, size_t len);
/* The drop-counter kind of a device-to-host message type. */
pdfs_link_tx_kind_t pdfs_link_kind(uint8_t type);
/* Count a frame of this kind that never reached the TX path as dropped. */
void pdfs_link_count_drop(pdfs_link_t *l, pdfs_link_tx_kind_t kind);
/* A drop counter saturated to u16 (TELEMETRY.tel_dropped). */
uint16_t pdfs_link_dropped_u16(const pdfs_link_t *l, pdfs_link_tx_kind_t kind);
/* Feed one received byte; returns 1 with *out for a valid frame (and accounts its seq). */
int pdfs_link_feed(pdfs_link_t *l, uint8_t byte, pdfs_frame_t *out);

#ifdef __cplusplus
}
#endif
#endif /* PDFS_LINK_H */
