/*
 * Placeholder application (replaced by the firmware's real app): proves that the
 * portable app, the core and each HAL link together. It only computes a CRC.
 */
#include "pdfs/app.h"

#include "pdfs/crc.h"

#include <stdint.h>

static volatile uint32_t g_app_id_crc;
static volatile uint32_t g_app_polls;

void app_init(void)
{
    static const char id[] = "pdfs";
    g_app_id_crc = pdfs_crc32(id, sizeof id - 1u);
}

void app_poll(void)
{
    g_app_polls = g_app_polls + 1u;
}
