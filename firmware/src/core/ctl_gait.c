/* act_v1 and the policy's own action map, gait messages and their ranges (control_internal.h). */
#include <math.h>

#include "control_internal.h"
#include "pdfs/act_v1.h"

/* the act_v1 map, generated from core/pdfs_core/spec/act_v1.py (pdfs/act_v1.h) */
void pdfs_ctl_action_to_gait(const float a[3], pdfs_gait_t *g)
{
    g->freq_hz = PDFS_ACT_V1_OFFSET_F + PDFS_ACT_V1_GAIN_F * a[0];
    g->amp_rad = (PDFS_ACT_V1_OFFSET_A + PDFS_ACT_V1_GAIN_A * a[1]) * DEG2RAD;
    g->bias_rad = (PDFS_ACT_V1_OFFSET_B + PDFS_ACT_V1_GAIN_B * a[2]) * DEG2RAD;
}

void pdfs_ctl_gait_to_action(const pdfs_gait_t *g, float a[3])
{
    a[0] = (g->freq_hz - PDFS_ACT_V1_OFFSET_F) * PDFS_ACT_V1_INV_GAIN_F;
    a[1] = (g->amp_rad * RAD2DEG - PDFS_ACT_V1_OFFSET_A) * PDFS_ACT_V1_INV_GAIN_A;
    a[2] = (g->bias_rad * RAD2DEG - PDFS_ACT_V1_OFFSET_B) * PDFS_ACT_V1_INV_GAIN_B;
}

/* the active policy's own action map (act_offset + act_gain * a), act_v1 without one */
void ctl_policy_action_to_gait(const pdfs_ctl_t *c, const float a[3], pdfs_gait_t *g)
{
    const pdfs_policy_t *p = &c->policy.active;
    if (!c->policy.has_active || p->act_offset == NULL || p->act_gain == NULL) {
        pdfs_ctl_action_to_gait(a, g);
        return;
    }
    g->freq_hz = p->act_offset[0] + p->act_gain[0] * a[0];
    g->amp_rad = (p->act_offset[1] + p->act_gain[1] * a[1]) * DEG2RAD;
    g->bias_rad = (p->act_offset[2] + p->act_gain[2] * a[2]) * DEG2RAD;
}

void ctl_gait_from_msg(const pdfs_msg_gait_t *m, pdfs_gait_t *g)
{
    g->freq_hz = (float)m->freq_mhz * 1e-3f;
    g->amp_rad = (float)m->amp_cdeg * 0.01f * DEG2RAD;
    g->bias_rad = (float)m->bias_cdeg * 0.01f * DEG2RAD;
}

int ctl_check_gait(const pdfs_msg_gait_t *m, uint16_t *detail, uint16_t first_field)
{
    if (m->freq_mhz < PDFS_FREQ_MHZ_MIN || m->freq_mhz > PDFS_FREQ_MHZ_MAX) {
        *detail = first_field;
        return PDFS_E_RANGE;
    }
    if (m->amp_cdeg < PDFS_AMP_CDEG_MIN || m->amp_cdeg > PDFS_AMP_CDEG_MAX) {
        *detail = (uint16_t)(first_field + 1u);
        return PDFS_E_RANGE;
    }
    if (m->bias_cdeg < PDFS_BIAS_CDEG_MIN || m->bias_cdeg > PDFS_BIAS_CDEG_MAX) {
        *detail = (uint16_t)(first_field + 2u);
        return PDFS_E_RANGE;
    }
    return 0;
}
