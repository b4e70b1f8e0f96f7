/*
 * Cortex-M4F entry points for running the policy kernel under an instruction-set emulator
 * (training/pdfs_train/export/arm_check.py, unicorn): no startup code, no main; the emulator
 * writes the buffers below, calls one function and reads the results back.
 * Built with the firmware's own policy.c and crc.c, never linked into the firmware.
 */
#include <stddef.h>
#include <stdint.h>

#include "pdfs/policy.h"

uint32_t arm_blob[PDFS_POLICY_MAX_BYTES / 4u];
float arm_obs[PDFS_POLICY_MAX_WIDTH];
float arm_action[PDFS_POLICY_MAX_WIDTH];
int8_t arm_codes[PDFS_POLICY_MAX_WIDTH * PDFS_POLICY_MAX_LAYERS];
pdfs_policy_t arm_policy;

/* len == 0: the compiled-in default policy; else arm_blob[0..len). */
int arm_load(uint32_t len)
{
    if (len == 0u) {
        return pdfs_policy_load(&arm_policy, pdfs_policy_default_blob, pdfs_policy_default_blob_len);
    }
    return pdfs_policy_load(&arm_policy, (const uint8_t *)arm_blob, len);
}

/* with_codes == 0: the deployment call (codes_out NULL), as the firmware makes it. */
int arm_infer(uint32_t with_codes)
{
    return pdfs_policy_infer(&arm_policy, arm_obs, arm_action, with_codes ? arm_codes : NULL);
}
