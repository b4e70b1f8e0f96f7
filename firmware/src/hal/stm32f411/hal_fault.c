/*
 * Fault handlers of the board (hal.h: hal_fault_last). HardFault, MemManage, BusFault and
 * UsageFault each record the fault, then reset the MCU, so that a board that crashed in the
 * tank comes back, says why (protocol.md: the FAULT event after BOOT, and HEALTH) and keeps
 * its failsafes. The record lives in .noinit RAM (stm32f411.ld: not zeroed by the startup
 * code), guarded by a magic word and a checksum; power-on leaves RAM random, which fails
 * the check, so "faults since power-on" starts at 0.
 *
 * What is recorded (PM0214 2.3.7 exception entry, 4.4.9-4.4.17 fault registers): the
 * exception number (IPSR), the stacked PC, LR and xPSR of the faulting context (from the
 * MSP or the PSP, as EXC_RETURN bit 2 says; only read if the frame lies inside SRAM, since
 * a stack overflow is a classic cause), CFSR, HFSR, MMFAR and BFAR, and the uptime.
 * The handler touches no peripheral but SCB, and resets with SYSRESETREQ (reported as
 * HAL_RESET_FAULT, since a record is pending).
 */
#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>

#include "board.h"
#include "hal/hal.h"
#include "stm32f411_regs.h"

#define FAULT_MAGIC 0x46415531u /* "FAU1" */
#define SRAM_START 0x20000000u
#define SRAM_END (0x20000000u + 128u * 1024u)

#define SW_RESET_MAGIC 0x52424F54u /* "RBOT": hal_system_reset asked for this reset */

typedef struct {
    uint32_t magic;
    uint32_t pending; /* 1: written by a handler, not yet taken by a boot */
    uint32_t sw_reset; /* SW_RESET_MAGIC: the firmware reset itself (REBOOT, fault) */
    hal_fault_record_t rec;
    uint32_t check; /* a simple checksum of the words above (magic .. rec) */
} fault_store_t;

static fault_store_t g_store __attribute__((section(".noinit")));
static hal_fault_record_t g_last;
static bool g_have_last;
static bool g_pending_at_boot;
static bool g_sw_reset_at_boot;

static uint32_t store_check(const fault_store_t *s)
{
    const uint32_t *w = (const uint32_t *)s;
    uint32_t h = 0x811C9DC5u;
    for (unsigned i = 0; i < (unsigned)(offsetof(fault_store_t, check) / 4u); i++) {
        h = (h ^ w[i]) * 0x01000193u; /* FNV-1a over words */
    }
    return h;
}

static bool store_valid(void)
{
    return g_store.magic == FAULT_MAGIC && g_store.check == store_check(&g_store);
}

void board_fault_init(void)
{
    g_pending_at_boot = false;
    g_sw_reset_at_boot = false;
    g_have_last = false;
    if (!store_valid()) {
        for (unsigned i = 0; i < sizeof g_store; i++) {
            ((volatile uint8_t *)&g_store)[i] = 0u;
        }
        g_store.magic = FAULT_MAGIC;
        g_store.check = store_check(&g_store);
    } else {
        g_sw_reset_at_boot = g_store.sw_reset == SW_RESET_MAGIC;
        if (g_store.pending) {
            g_pending_at_boot = true;
            g_last = g_store.rec;
            g_have_last = true;
        }
        g_store.pending = 0u;
        g_store.sw_reset = 0u;
        g_store.check = store_check(&g_store);
    }
    SCB_SHCSR |= SCB_SHCSR_MEMFAULTENA | SCB_SHCSR_BUSFAULTENA | SCB_SHCSR_USGFAULTENA;
}

bool board_fault_pending(void)
{
    return g_pending_at_boot;
}

bool board_sw_reset_requested(void)
{
    return g_sw_reset_at_boot;
}

void board_note_sw_reset(void)
{
    if (!store_valid()) {
        return; /* board_fault_init makes it valid at every boot */
    }
    g_store.sw_reset = SW_RESET_MAGIC;
    g_store.check = store_check(&g_store);
}

bool hal_fault_last(hal_fault_record_t *out)
{
    if (g_have_last) {
        *out = g_last;
    }
    return g_have_last;
}

/* Called by the naked handlers below with the stacked frame, EXC_RETURN and IPSR. */
void board_fault_record(const uint32_t *frame, uint32_t exc_return, uint32_t ipsr)
    __attribute__((used, noreturn));
void board_fault_record(const uint32_t *frame, uint32_t exc_return, uint32_t ipsr)
{
    (void)exc_return;
    const uint32_t count = store_valid() ? g_store.rec.count : 0u;
    hal_fault_record_t r = {0};
    r.count = count + 1u;
    r.exception = (uint8_t)(ipsr & 0x1FFu);
    const uintptr_t f = (uintptr_t)frame;
    if (f >= SRAM_START && f + 32u <= SRAM_END && (f & 3u) == 0u) {
        r.lr = frame[5];
        r.pc = frame[6];
        r.psr = frame[7];
    }
    r.cfsr = SCB_CFSR;
    r.hfsr = SCB_HFSR;
    r.mmfar = SCB_MMFAR;
    r.bfar = SCB_BFAR;
    r.uptime_ms = hal_time_ms();
    g_store.magic = FAULT_MAGIC;
    g_store.rec = r;
    g_store.pending = 1u;
    g_store.sw_reset = SW_RESET_MAGIC;
    g_store.check = store_check(&g_store);
    SCB_CFSR = r.cfsr; /* write-one-to-clear, for the next boot's reading */
    SCB_HFSR = r.hfsr;
    hal_system_reset();
    for (;;) { /* hal_system_reset does not return; this tells the compiler so */
    }
}

/* r0 = the stacked frame (MSP or PSP by EXC_RETURN bit 2), r1 = EXC_RETURN, r2 = IPSR */
#define FAULT_ENTRY(name)                                                                   \
    __attribute__((naked)) void name(void)                                                \
    {                                                                                       \
        __asm__ volatile("tst lr, #4\n\t"                                                   \
                         "ite eq\n\t"                                                       \
                         "mrseq r0, msp\n\t"                                                \
                         "mrsne r0, psp\n\t"                                                \
                         "mov r1, lr\n\t"                                                   \
                         "mrs r2, ipsr\n\t"                                                 \
                         "b board_fault_record\n\t");                                       \
    }

void HardFault_Handler(void);
void MemManage_Handler(void);
void BusFault_Handler(void);
void UsageFault_Handler(void);
FAULT_ENTRY(HardFault_Handler)
FAULT_ENTRY(MemManage_Handler)
FAULT_ENTRY(BusFault_Handler)
FAULT_ENTRY(UsageFault_Handler)
