/* HEALTH: fill from the HAL, encode, decode (pdfs/health.h, protocol.md). */
#include "pdfs/health.h"

#include <string.h>

#include "hal/hal.h"
#include "pdfs/proto.h"

static void copy_name(char *dst, size_t n, const char *src)
{
    memset(dst, 0, n);
    const size_t len = strlen(src);
    memcpy(dst, src, len < n ? len : n);
}

void pdfs_health_fill(pdfs_msg_health_t *m)
{
    memset(m, 0, sizeof *m);
    hal_clock_info_t clk;
    hal_clock_info(&clk);
    m->clock_source = clk.source;
    m->clock_flags = (uint8_t)((clk.hse_failed ? 1u : 0u) | (clk.pll_failed ? 2u : 0u));
    m->sysclk_hz = clk.sysclk_hz;
    m->hclk_hz = clk.hclk_hz;
    m->pclk1_hz = clk.pclk1_hz;
    m->pclk2_hz = clk.pclk2_hz;
    copy_name(m->target, sizeof m->target, hal_board_name());
    copy_name(m->mcu, sizeof m->mcu, hal_mcu_name());
    hal_fault_record_t f;
    if (hal_fault_last(&f)) {
        m->fault_count = f.count;
        m->fault_exception = f.exception;
        m->fault_pc = f.pc;
        m->fault_lr = f.lr;
        m->fault_psr = f.psr;
        m->fault_cfsr = f.cfsr;
        m->fault_hfsr = f.hfsr;
        m->fault_mmfar = f.mmfar;
        m->fault_bfar = f.bfar;
        m->fault_uptime_ms = f.uptime_ms;
    }
}

size_t pdfs_msg_encode_health(uint8_t *p, const pdfs_msg_health_t *m)
{
    p[0] = m->req_type;
    p[1] = m->req_seq;
    p[2] = m->clock_source;
    p[3] = m->clock_flags;
    pdfs_msg_wr_u32(p + 4, m->sysclk_hz);
    pdfs_msg_wr_u32(p + 8, m->hclk_hz);
    pdfs_msg_wr_u32(p + 12, m->pclk1_hz);
    pdfs_msg_wr_u32(p + 16, m->pclk2_hz);
    memcpy(p + 20, m->target, 16);
    memcpy(p + 36, m->mcu, 12);
    pdfs_msg_wr_u32(p + 48, m->fault_count);
    p[52] = m->fault_exception;
    p[53] = p[54] = p[55] = 0;
    const uint32_t words[8] = {m->fault_pc, m->fault_lr, m->fault_psr, m->fault_cfsr,
                               m->fault_hfsr, m->fault_mmfar, m->fault_bfar, m->fault_uptime_ms};
    for (unsigned i = 0; i < 8u; i++) {
        pdfs_msg_wr_u32(p + 56 + 4 * i, words[i]);
    }
    return PDFS_LEN_HEALTH;
}

int pdfs_msg_decode_health(const uint8_t *p, size_t n, pdfs_msg_health_t *m)
{
    if (n != PDFS_LEN_HEALTH) {
        return PDFS_E_BAD_LENGTH;
    }
    memset(m, 0, sizeof *m);
    m->req_type = p[0];
    m->req_seq = p[1];
    m->clock_source = p[2];
    m->clock_flags = p[3];
    m->sysclk_hz = pdfs_msg_rd_u32(p + 4);
    m->hclk_hz = pdfs_msg_rd_u32(p + 8);
    m->pclk1_hz = pdfs_msg_rd_u32(p + 12);
    m->pclk2_hz = pdfs_msg_rd_u32(p + 16);
    memcpy(m->target, p + 20, 16);
    memcpy(m->mcu, p + 36, 12);
    m->fault_count = pdfs_msg_rd_u32(p + 48);
    m->fault_exception = p[52];
    uint32_t *words[8] = {&m->fault_pc, &m->fault_lr, &m->fault_psr, &m->fault_cfsr,
                          &m->fault_hfsr, &m->fault_mmfar, &m->fault_bfar, &m->fault_uptime_ms};
    for (unsigned i = 0; i < 8u; i++) {
        *words[i] = pdfs_msg_rd_u32(p + 56 + 4 * i);
    }
    return 0;
}
