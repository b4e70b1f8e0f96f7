/*
 * HEALTH (protocol.md): the board's identity and health beyond INFO, in one reply to
 * GET_HEALTH: the target (board and MCU names), the clock tree as it actually runs and
 * whether it fell back from the crystal, and the CPU fault that caused the last reset
 * (hal_fault_last), so a lab can read why its board crashed.
 *
 * HEALTH payload, 88 bytes, little-endian:
 *   req_type:u8 req_seq:u8 clock_source:u8 clock_flags:u8 (bit 0 HSE failed, bit 1 PLL failed)
 *   sysclk_hz:u32 hclk_hz:u32 pclk1_hz:u32 pclk2_hz:u32
 *   target:char[16] mcu:char[12]                          (NUL-padded)
 *   fault_count:u32                                       (faults since power-on)
 *   fault_exception:u8 (0: the last reset was not a fault; 3 HardFault .. 6 UsageFault)
 *   pad:u8[3]
 *   fault_pc:u32 fault_lr:u32 fault_psr:u32 fault_cfsr:u32 fault_hfsr:u32
 *   fault_mmfar:u32 fault_bfar:u32 fault_uptime_ms:u32
 */
#ifndef PDFS_HEALTH_H
#define PDFS_HEALTH_H

#include <stddef.h>
#include <stdint.h>

#include "pdfs/err.h"

#ifdef __cplusplus
extern "C" {
#endif

#define PDFS_LEN_HEALTH 88u

typedef struct {
    uint8_t req_type, req_seq, clock_source, clock_flags;
    uint32_t sysclk_hz, hclk_hz, pclk1_hz, pclk2_hz;
    char target[16];
    char mcu[12];
    uint32_t fault_count;
    uint8_t fault_exception;
    uint32_t fault_pc, fault_lr, fault_psr, fault_cfsr, fault_hfsr, fault_mmfar, fault_bfar;
    uint32_t fault_uptime_ms;
} pdfs_msg_health_t;

/* Fills everything but req_type / req_seq from the HAL. */
void pdfs_health_fill(pdfs_msg_health_t *m);
size_t pdfs_msg_encode_health(uint8_t *p, const pdfs_msg_health_t *m);
PDFS_MUST_CHECK int pdfs_msg_decode_health(const uint8_t *p, size_t n, pdfs_msg_health_t *m);

#ifdef __cplusplus
}
#endif
#endif /* PDFS_HEALTH_H */
