/* Command handler: NACK/ACK, range checks, dispatch to the control core; see
 * pdfs/commands.h. */
#include "pdfs/commands.h"

#include <string.h>

#include "pdfs/health.h"
#include "pdfs/proto.h"

static void ack(pdfs_link_t *link, const pdfs_frame_t *f)
{
    uint8_t p[PDFS_LEN_ACK];
    const size_t n = pdfs_msg_encode_ack(p, f->type, f->seq);
    (void)pdfs_link_send(link, PDFS_MSG_ACK, p, n);
}

static void nack(pdfs_cmd_state_t *st, pdfs_link_t *link, const pdfs_frame_t *f, int err,
                 uint16_t detail)
{
    uint8_t p[PDFS_LEN_NACK];
    const pdfs_msg_nack_t m = {f->type, f->seq, (uint8_t)(-err), detail};
    const size_t n = pdfs_msg_encode_nack(p, &m);
    st->nacks++;
    (void)pdfs_link_send(link, PDFS_MSG_NACK, p, n);
}

static void reply(pdfs_cmd_state_t *st, pdfs_link_t *link, const pdfs_frame_t *f, int rc,
                  uint16_t detail)
{
    if (rc == 0) {
        ack(link, f);
    } else {
        nack(st, link, f, rc, detail);
    }
}

static void param_value(pdfs_cmd_state_t *st, pdfs_ctl_t *ctl, pdfs_link_t *link,
                        const pdfs_frame_t *f, uint16_t id)
{
    pdfs_msg_param_value_t m = {f->type, f->seq, id, 0.0f, 0.0f, 0.0f};
    if (pdfs_params_get(&ctl->params, id, &m.value) != 0 ||
        pdfs_params_range(id, &m.min, &m.max) != 0) {
        nack(st, link, f, PDFS_E_UNKNOWN_PARAM, 0);
        return;
    }
    uint8_t p[PDFS_LEN_PARAM_VALUE];
    const size_t n = pdfs_msg_encode_param_value(p, &m);
    (void)pdfs_link_send(link, PDFS_MSG_PARAM_VALUE, p, n);
}

static bool empty(pdfs_cmd_state_t *st, pdfs_link_t *link, const pdfs_frame_t *f)
{
    if (f->len != 0u) {
        nack(st, link, f, PDFS_E_BAD_LENGTH, 0);
        return false;
    }
    return true;
}

void pdfs_cmd_handle(pdfs_cmd_state_t *st, pdfs_ctl_t *ctl, pdfs_link_t *link,
                     const pdfs_frame_t *f, uint32_t now_us, void (*kick)(void))
{
    uint16_t detail = 0;
    int rc;

    /* any valid frame counts as host traffic for the failsafe */
    pdfs_ctl_host_seen(ctl, now_us);

    if (f->ver != 1u) {
        st->version_errors++;
        nack(st, link, f, PDFS_E_PROTO_VERSION, f->ver);
        return;
    }

    switch (f->type) {
    case PDFS_MSG_HELLO: {
        if (!empty(st, link, f)) {
            return;
        }
        pdfs_msg_info_t info;
        pdfs_ctl_fill_info(ctl, &info, now_us);
        info.req_type = f->type;
        info.req_seq = f->seq;
        uint8_t p[PDFS_LEN_INFO];
        const size_t n = pdfs_msg_encode_info(p, &info);
        (void)pdfs_link_send(link, PDFS_MSG_INFO, p, n);
        return;
    }
    case PDFS_MSG_PING:
        if (empty(st, link, f)) {
            ack(link, f);
        }
        return;
#if defined(PDFS_TEST_COMMANDS) && PDFS_TEST_COMMANDS
    case PDFS_MSG_DEBUG_FAULT:
        if (f->len != 1u || f->payload[0] < 1u || f->payload[0] > 2u) {
            nack(st, link, f, f->len != 1u ? PDFS_E_BAD_LENGTH : PDFS_E_RANGE, 0);
            return;
        }
        if (f->payload[0] == 1u) {
            /* 0xCCCCCCC0: external device region, nothing there on the F411 (BusFault) */
            (void)*(volatile uint32_t *)(uintptr_t)0xCCCCCCC0u;
        }
        __builtin_trap(); /* UDF: UsageFault (UNDEFINSTR); also the end of kind 1 if it read */
#endif
    case PDFS_MSG_GET_HEALTH: {
        if (!empty(st, link, f)) {
            return;
        }
        pdfs_msg_health_t h;
        pdfs_health_fill(&h);
        h.req_type = f->type;
        h.req_seq = f->seq;
        uint8_t p[PDFS_LEN_HEALTH];
        const size_t n = pdfs_msg_encode_health(p, &h);
        (void)pdfs_link_send(link, PDFS_MSG_HEALTH, p, n);
        return;
    }
    case PDFS_MSG_SET_GAIT: {
        pdfs_msg_gait_t m;
        rc = pdfs_msg_decode_gait(f->payload, f->len, &m);
        if (rc == 0) {
            rc = pdfs_ctl_set_gait(ctl, &m, &detail);
        }
        reply(st, link, f, rc, detail);
        return;
    }
    case PDFS_MSG_SET_ACTION: {
        pdfs_msg_set_action_t m;
        rc = pdfs_msg_decode_set_action(f->payload, f->len, &m);
        if (rc == 0) {
            rc = pdfs_ctl_set_action(ctl, &m, now_us, &detail);
        }
        reply(st, link, f, rc, detail);
        return;
    }
    case PDFS_MSG_START_TRIAL: {
        pdfs_msg_start_trial_t m;
        rc = pdfs_msg_decode_start_trial(f->payload, f->len, &m);
        if (rc == 0) {
            rc = pdfs_ctl_start_trial(ctl, &m, now_us, &detail);
        }
        /* ACK before the first CYCLE: replies go out first, then what interrupts queued */
        reply(st, link, f, rc, detail);
        return;
    }
    case PDFS_MSG_STOP:
        if (f->len != PDFS_LEN_STOP) {
            nack(st, link, f, PDFS_E_BAD_LENGTH, 0);
            return;
        }
        /* a safety command: it stops whatever the reason byte says */
        pdfs_ctl_stop(ctl, now_us);
        ack(link, f);
        return;
    case PDFS_MSG_POS_FIX: {
        pdfs_msg_pos_fix_t m;
        if (pdfs_msg_decode_pos_fix(f->payload, f->len, &m) == 0) {
            pdfs_ctl_pos_fix(ctl, &m, now_us);
        } else {
            nack(st, link, f, PDFS_E_BAD_LENGTH, 0); /* no reply when valid; a wrong
                                                     * length is still a NACK */
        }
        return;
    }
    case PDFS_MSG_PARAM_GET:
        if (f->len != PDFS_LEN_PARAM_GET) {
            nack(st, link, f, PDFS_E_BAD_LENGTH, 0);
            return;
        }
        param_value(st, ctl, link, f, pdfs_rd_u16(f->payload));
        return;
    case PDFS_MSG_PARAM_SET: {
        pdfs_msg_param_set_t m;
        rc = pdfs_msg_decode_param_set(f->payload, f->len, &m);
        if (rc == 0) {
            rc = pdfs_ctl_param_set(ctl, m.id, m.value);
        }
        if (rc != 0) {
            nack(st, link, f, rc, rc == PDFS_E_RANGE ? 1u : 0u);
            return;
        }
        param_value(st, ctl, link, f, m.id);
        return;
    }
    case PDFS_MSG_POLICY_BEGIN: {
        pdfs_msg_policy_begin_t m;
        rc = pdfs_msg_decode_policy_begin(f->payload, f->len, &m);
        if (rc == 0 && pdfs_ctl_in_trial(ctl)) {
            rc = PDFS_E_STATE;
        }
        if (rc == 0) {
            rc = pdfs_policy_store_begin(&ctl->policy, m.size, m.crc32);
        }
        reply(st, link, f, rc, 0);
        return;
    }
    case PDFS_MSG_POLICY_CHUNK:
        if (f->len < PDFS_LEN_POLICY_CHUNK_MIN || f->len > PDFS_LEN_POLICY_CHUNK_MAX) {
            nack(st, link, f, PDFS_E_BAD_LENGTH, 0);
            return;
        }
        rc = pdfs_policy_store_chunk(&ctl->policy, pdfs_rd_u32(f->payload), f->payload + 4,
                                     (size_t)f->len - 4u);
        reply(st, link, f, rc, 0);
        return;
    case PDFS_MSG_POLICY_COMMIT:
        if (!empty(st, link, f)) {
            return;
        }
        if (pdfs_ctl_in_trial(ctl)) {
            nack(st, link, f, PDFS_E_STATE, 0);
            return;
        }
        rc = pdfs_policy_store_commit(&ctl->policy, kick);
        if (rc == 0 || rc == PDFS_E_FLASH) {
            pdfs_ctl_event(ctl, PDFS_EVT_POLICY_ACTIVE, ctl->policy.source, now_us);
        }
        reply(st, link, f, rc, 0);
        return;
    case PDFS_MSG_POLICY_REVERT:
        if (!empty(st, link, f)) {
            return;
        }
        if (pdfs_ctl_in_trial(ctl)) {
            nack(st, link, f, PDFS_E_STATE, 0);
            return;
        }
        rc = pdfs_policy_store_revert(&ctl->policy, kick);
        pdfs_ctl_event(ctl, PDFS_EVT_POLICY_ACTIVE, ctl->policy.source, now_us);
        reply(st, link, f, rc, 0);
        return;
    case PDFS_MSG_REBOOT:
        if (!empty(st, link, f)) {
            return;
        }
        ack(link, f);
        st->reboot_requested = true;
        return;
    default:
        nack(st, link, f, PDFS_E_UNKNOWN_TYPE, 0);
        return;
    }
}
