/* Command handler: NACK/ACK, range checks, retries, dispatch to the control core; see
 * pdfs/commands.h. */
#include "pdfs/commands.h"

#include <string.h>

#include "hal/hal.h"
#include "pdfs/health.h"
#include "pdfs/proto.h"

/* every reply goes out here: remembered for a retry of a command with an effect */
static void send_reply(pdfs_cmd_state_t *st, pdfs_link_t *link, const pdfs_frame_t *f,
                       uint32_t now_us, uint8_t type, const uint8_t *p, size_t n)
{
    pdfs_retry_store(&st->retry, f, now_us, type, p, (uint8_t)n);
    (void)pdfs_link_send(link, type, p, n); /* a dropped reply is counted; a retry resends it */
}

static void ack(pdfs_cmd_state_t *st, pdfs_link_t *link, const pdfs_frame_t *f, uint32_t now_us)
{
    uint8_t p[PDFS_LEN_ACK];
    const size_t n = pdfs_msg_encode_ack(p, f->type, f->seq);
    send_reply(st, link, f, now_us, PDFS_MSG_ACK, p, n);
}

static void nack(pdfs_cmd_state_t *st, pdfs_link_t *link, const pdfs_frame_t *f, uint32_t now_us,
                 int err, uint16_t detail)
{
    uint8_t p[PDFS_LEN_NACK];
    const pdfs_msg_nack_t m = {f->type, f->seq, (uint8_t)(-err), detail};
    const size_t n = pdfs_msg_encode_nack(p, &m);
    st->nacks++;
    send_reply(st, link, f, now_us, PDFS_MSG_NACK, p, n);
}

static void reply(pdfs_cmd_state_t *st, pdfs_link_t *link, const pdfs_frame_t *f, uint32_t now_us,
                  int rc, uint16_t detail)
{
    if (rc == 0) {
        ack(st, link, f, now_us);
    } else {
        nack(st, link, f, now_us, rc, detail);
    }
}

static void param_value(pdfs_cmd_state_t *st, pdfs_ctl_t *ctl, pdfs_link_t *link,
                        const pdfs_frame_t *f, uint32_t now_us, uint16_t id)
{
    pdfs_msg_param_value_t m = {f->type, f->seq, id, 0.0f, 0.0f, 0.0f};
    if (pdfs_params_get(&ctl->params, id, &m.value) != 0 ||
        pdfs_params_range(id, &m.min, &m.max) != 0) {
        nack(st, link, f, now_us, PDFS_E_UNKNOWN_PARAM, 0);
        return;
    }
    uint8_t p[PDFS_LEN_PARAM_VALUE];
    const size_t n = pdfs_msg_encode_param_value(p, &m);
    send_reply(st, link, f, now_us, PDFS_MSG_PARAM_VALUE, p, n);
}

static void info(pdfs_cmd_state_t *st, pdfs_ctl_t *ctl, pdfs_link_t *link, const pdfs_frame_t *f,
                 uint32_t now_us)
{
    pdfs_msg_info_t m;
    pdfs_ctl_fill_info(ctl, &m, now_us);
    m.req_type = f->type;
    m.req_seq = f->seq;
    for (unsigned k = 0; k < PDFS_LINK_TX_KINDS; k++) {
        m.tx_dropped[k] = link->tx_dropped[k];
    }
    m.rx_crc_errors = link->rx.stats.crc_errors;
    m.rx_framing_errors = link->rx.stats.framing_errors;
    m.rx_seq_gaps = link->rx_seq_gaps;
    m.rx_seq_behind = link->rx_seq_behind;
    m.rx_retries = st->retry.retries;
    m.rx_overflow_bytes = hal_uart_rx_lost();
    uint8_t p[PDFS_LEN_INFO];
    const size_t n = pdfs_msg_encode_info(p, &m);
    send_reply(st, link, f, now_us, PDFS_MSG_INFO, p, n);
}

static bool empty(pdfs_cmd_state_t *st, pdfs_link_t *link, const pdfs_frame_t *f, uint32_t now_us)
{
    if (f->len != 0u) {
        nack(st, link, f, now_us, PDFS_E_BAD_LENGTH, 0);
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

    /* the order of the checks (protocol.md "Replies"): version, retry, type, length, then
     * each command's values (E_RANGE and the like) before the state (E_STATE) */
    if (f->ver != PDFS_PROTO_VERSION) {
        st->version_errors++;
        nack(st, link, f, now_us, PDFS_E_PROTO_VERSION, PDFS_PROTO_VERSION);
        return;
    }
    const pdfs_retry_slot_t *again = pdfs_retry_find(&st->retry, f, now_us);
    if (again != NULL) {
        /* a retry of a command already handled: the same reply, no second effect */
        st->retry.retries++;
        (void)pdfs_link_send(link, again->reply_type, again->reply, again->reply_len);
        return;
    }

    switch (f->type) {
    case PDFS_MSG_HELLO:
        if (empty(st, link, f, now_us)) {
            info(st, ctl, link, f, now_us);
        }
        return;
    case PDFS_MSG_PING:
        if (empty(st, link, f, now_us)) {
            ack(st, link, f, now_us);
        }
        return;
#if defined(PDFS_TEST_COMMANDS) && PDFS_TEST_COMMANDS
    case PDFS_MSG_DEBUG_FAULT:
        if (f->len != 1u || f->payload[0] < 1u || f->payload[0] > 2u) {
            nack(st, link, f, now_us, f->len != 1u ? PDFS_E_BAD_LENGTH : PDFS_E_RANGE, 0);
            return;
        }
        if (f->payload[0] == 1u) {
            /* 0xCCCCCCC0: external device region, nothing there on the F411 (BusFault) */
            (void)*(volatile uint32_t *)(uintptr_t)0xCCCCCCC0u;
        }
        __builtin_trap(); /* UDF: UsageFault (UNDEFINSTR); also the end of kind 1 if it read */
#endif
    case PDFS_MSG_GET_HEALTH: {
        if (!empty(st, link, f, now_us)) {
            return;
        }
        pdfs_msg_health_t h;
        pdfs_health_fill(&h);
        h.req_type = f->type;
        h.req_seq = f->seq;
        uint8_t p[PDFS_LEN_HEALTH];
        const size_t n = pdfs_msg_encode_health(p, &h);
        send_reply(st, link, f, now_us, PDFS_MSG_HEALTH, p, n); /* not remembered: answered afresh */
        return;
    }
    case PDFS_MSG_SET_GAIT: {
        pdfs_msg_gait_t m;
        rc = pdfs_msg_decode_gait(f->payload, f->len, &m);
        if (rc == 0) {
            rc = pdfs_ctl_set_gait(ctl, &m, &detail);
        }
        reply(st, link, f, now_us, rc, detail);
        return;
    }
    case PDFS_MSG_SET_ACTION: {
        pdfs_msg_set_action_t m;
        rc = pdfs_msg_decode_set_action(f->payload, f->len, &m);
        if (rc == 0) {
            rc = pdfs_ctl_set_action(ctl, &m, now_us, &detail);
        }
        reply(st, link, f, now_us, rc, detail);
        return;
    }
    case PDFS_MSG_START_TRIAL: {
        pdfs_msg_start_trial_t m;
        rc = pdfs_msg_decode_start_trial(f->payload, f->len, &m);
        if (rc == 0) {
            rc = pdfs_ctl_start_trial(ctl, &m, now_us, &detail);
        }
        /* ACK before the first CYCLE: replies go out first, then what interrupts queued */
        reply(st, link, f, now_us, rc, detail);
        return;
    }
    case PDFS_MSG_STOP:
        if (f->len != PDFS_LEN_STOP) {
            nack(st, link, f, now_us, PDFS_E_BAD_LENGTH, 0);
            return;
        }
        /* a safety command: it stops whatever the reason byte says */
        pdfs_ctl_stop(ctl, now_us);
        ack(st, link, f, now_us);
        return;
    case PDFS_MSG_POS_FIX: {
        pdfs_msg_pos_fix_t m;
        if (pdfs_msg_decode_pos_fix(f->payload, f->len, &m) == 0) {
            pdfs_ctl_pos_fix(ctl, &m, now_us);
        } else {
            nack(st, link, f, now_us, PDFS_E_BAD_LENGTH, 0); /* no reply when valid; a wrong
                                                     * length is still a NACK */
        }
        return;
    }
    case PDFS_MSG_PARAM_GET:
        if (f->len != PDFS_LEN_PARAM_GET) {
            nack(st, link, f, now_us, PDFS_E_BAD_LENGTH, 0);
            return;
        }
        param_value(st, ctl, link, f, now_us, pdfs_msg_rd_u16(f->payload));
        return;
    case PDFS_MSG_PARAM_SET: {
        pdfs_msg_param_set_t m;
        rc = pdfs_msg_decode_param_set(f->payload, f->len, &m);
        if (rc == 0) {
            rc = pdfs_ctl_param_set(ctl, m.id, m.value);
        }
        if (rc != 0) {
            nack(st, link, f, now_us, rc, rc == PDFS_E_RANGE ? 1u : 0u);
            return;
        }
        param_value(st, ctl, link, f, now_us, m.id);
        return;
    }
    case PDFS_MSG_POLICY_BEGIN: {
        pdfs_msg_policy_begin_t m;
        rc = pdfs_msg_decode_policy_begin(f->payload, f->len, &m);
        if (rc == 0) {
            rc = pdfs_policy_store_check_size(m.size);
        }
        if (rc == 0 && pdfs_ctl_in_trial(ctl)) {
            rc = PDFS_E_STATE;
        }
        if (rc == 0) {
            rc = pdfs_policy_store_begin(&ctl->policy, m.size, m.crc32);
        }
        reply(st, link, f, now_us, rc, 0);
        return;
    }
    case PDFS_MSG_POLICY_CHUNK:
        if (f->len < PDFS_LEN_POLICY_CHUNK_MIN || f->len > PDFS_LEN_POLICY_CHUNK_MAX) {
            nack(st, link, f, now_us, PDFS_E_BAD_LENGTH, 0);
            return;
        }
        rc = pdfs_policy_store_chunk(&ctl->policy, pdfs_msg_rd_u32(f->payload), f->payload + 4,
                                     (size_t)f->len - 4u);
        /* E_OFFSET's detail is the offset the board expects next: an upload resumes there */
        reply(st, link, f, now_us, rc,
              rc == PDFS_E_OFFSET ? (uint16_t)ctl->policy.next : 0u);
        return;
    case PDFS_MSG_POLICY_COMMIT:
        if (!empty(st, link, f, now_us)) {
            return;
        }
        if (pdfs_ctl_in_trial(ctl)) {
            nack(st, link, f, now_us, PDFS_E_STATE, 0);
            return;
        }
        rc = pdfs_policy_store_commit(&ctl->policy, kick);
        if (rc == 0 || rc == PDFS_E_FLASH) {
            pdfs_ctl_event(ctl, PDFS_EVT_POLICY_ACTIVE, ctl->policy.source, now_us);
        }
        reply(st, link, f, now_us, rc, 0);
        return;
    case PDFS_MSG_POLICY_REVERT:
        if (!empty(st, link, f, now_us)) {
            return;
        }
        if (pdfs_ctl_in_trial(ctl)) {
            nack(st, link, f, now_us, PDFS_E_STATE, 0);
            return;
        }
        rc = pdfs_policy_store_revert(&ctl->policy, kick);
        pdfs_ctl_event(ctl, PDFS_EVT_POLICY_ACTIVE, ctl->policy.source, now_us);
        reply(st, link, f, now_us, rc, 0);
        return;
    case PDFS_MSG_REBOOT:
        if (!empty(st, link, f, now_us)) {
            return;
        }
        ack(st, link, f, now_us);
        st->reboot_requested = true;
        return;
    default:
        nack(st, link, f, now_us, PDFS_E_UNKNOWN_TYPE, 0);
        return;
    }
}
