/* The event, CYCLE and telemetry-sample queues: filled by the interrupts (and by the main
 * loop in a critical section), sent by the main loop; what could not be queued is counted as
 * dropped, by kind (control_internal.h). */
#include <string.h>

#include "hal/hal.h"
#include "control_internal.h"

void pdfs_ctl_event(pdfs_ctl_t *c, uint8_t code, int32_t value, uint32_t now_us)
{
    const uint32_t irq = hal_irq_save();
    uint8_t slot;
    if (ctl_ring_push_slot(&c->ev_idx, PDFS_EVENT_QUEUE, &slot)) {
        c->events[slot].t_us = now_us;
        c->events[slot].code = code;
        c->events[slot].value = value;
        ctl_ring_commit(&c->ev_idx, PDFS_EVENT_QUEUE);
    } else {
        c->events_lost++;
    }
    hal_irq_restore(irq);
}

void ctl_push_cycle(pdfs_ctl_t *c, uint32_t now_us, uint8_t decided_by, const float *obs)
{
    uint8_t slot;
    if (!ctl_ring_push_slot(&c->cyc_idx, PDFS_CYCLE_QUEUE, &slot)) {
        c->cycles_lost++;
        return;
    }
    pdfs_msg_cycle_t *m = &c->cycles[slot];
    m->t_us = now_us;
    m->cycle = c->cycle;
    m->decided_by = decided_by;
    memcpy(m->obs, obs, sizeof m->obs);
    for (int i = 0; i < 3; i++) {
        m->action[i] = (int16_t)ctl_round_sat(c->action[i] * 10000.0f, -10000, 10000);
    }
    m->freq_mhz = (uint16_t)ctl_round_sat(c->cpg.tgt_nu * 1000.0f, 0, 65535);
    m->amp_cdeg = (uint16_t)ctl_round_sat(c->cpg.tgt_r * RAD2DEG * 100.0f, 0, 65535);
    m->bias_cdeg = (int16_t)ctl_round_sat(c->cpg.tgt_b * RAD2DEG * 100.0f, -32768, 32767);
    ctl_ring_commit(&c->cyc_idx, PDFS_CYCLE_QUEUE);
}

void pdfs_ctl_flush(pdfs_ctl_t *c, pdfs_link_t *link)
{
    uint8_t buf[PDFS_LEN_CYCLE];
    uint8_t slot;
    /* what the interrupts could not queue counts as dropped, by kind */
    const uint32_t irq = hal_irq_save();
    const uint32_t lost[3] = {c->events_lost, c->cycles_lost, c->samples_lost};
    c->events_lost = c->cycles_lost = c->samples_lost = 0;
    hal_irq_restore(irq);
    static const pdfs_link_tx_kind_t kinds[3] = {PDFS_LINK_TX_EVENT, PDFS_LINK_TX_CYCLE, PDFS_LINK_TX_TELEMETRY};
    for (unsigned k = 0; k < 3u; k++) {
        for (uint32_t i = 0; i < lost[k]; i++) {
            pdfs_link_count_drop(link, kinds[k]);
        }
    }
    while (ctl_ring_pop_slot(&c->ev_idx, &slot)) {
        const size_t n = pdfs_msg_encode_event(buf, &c->events[slot]);
        ctl_ring_release(&c->ev_idx, PDFS_EVENT_QUEUE);
        (void)pdfs_link_send(link, PDFS_MSG_EVENT, buf, n);
    }
    while (ctl_ring_pop_slot(&c->cyc_idx, &slot)) {
        const size_t n = pdfs_msg_encode_cycle(buf, &c->cycles[slot]);
        ctl_ring_release(&c->cyc_idx, PDFS_CYCLE_QUEUE);
        (void)pdfs_link_send(link, PDFS_MSG_CYCLE, buf, n);
    }
    while (ctl_ring_pop_slot(&c->smp_idx, &slot)) {
        pdfs_msg_telemetry_t t = c->samples[slot];
        ctl_ring_release(&c->smp_idx, PDFS_SAMPLE_QUEUE);
        t.tel_dropped = pdfs_link_dropped_u16(link, PDFS_LINK_TX_TELEMETRY);
        const size_t n = pdfs_msg_encode_telemetry(buf, &t);
        (void)pdfs_link_send(link, PDFS_MSG_TELEMETRY, buf, n);
    }
}
