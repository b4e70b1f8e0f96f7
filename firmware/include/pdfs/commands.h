/*
 * Command handler: one valid frame from the host in, one reply out (ACK, NACK with an error
 * code, or the typed reply), except POS_FIX which has none (docs/protocol.md). A retry (the
 * same frame again, same seq) gets the reply again without a second effect (pdfs/retry.h).
 * Out-of-range values are refused with NACK E_RANGE and change nothing.
 */
#ifndef PDFS_COMMANDS_H
#define PDFS_COMMANDS_H

#include <stdbool.h>
#include <stdint.h>

#include "pdfs/control.h"
#include "pdfs/frame.h"
#include "pdfs/link.h"
#include "pdfs/retry.h"

#ifdef __cplusplus
extern "C" {
#endif

typedef struct {
    bool reboot_requested; /* REBOOT was ACKed: the main loop resets once it is sent */
    uint32_t nacks;        /* NACKs sent */
    uint32_t version_errors;
    pdfs_retry_cache_t retry; /* replies of recent commands, for host retries */
} pdfs_cmd_state_t;

/* Handle one frame decoded by the link. now_us: board time of reception. kick: called
 * around long flash operations (the watchdog reload), may be NULL. */
void pdfs_cmd_handle(pdfs_cmd_state_t *st, pdfs_ctl_t *ctl, pdfs_link_t *link,
                     const pdfs_frame_t *f, uint32_t now_us, void (*kick)(void));

#ifdef __cplusplus
}
#endif
#endif /* PDFS_COMMANDS_H */
