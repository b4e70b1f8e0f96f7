/*
 * CRC-32 and CRC-16 used by the serial protocol and the policy blob.
 *
 * CRC-32: IEEE 802.3, reflected, poly 0x04C11DB7 (0xEDB88320 reflected), init and
 *         xor-out 0xFFFFFFFF. Same value as Python's zlib.crc32 / binascii.crc32.
 *         check("123456789") = 0xCBF43926.
 * CRC-16: CCITT-FALSE, poly 0x1021, init 0xFFFF, not reflected, no xor-out.
 *         check("123456789") = 0x29B1.
 *
 * Both are incremental: the value returned for a prefix is passed back in for the
 * rest. Start CRC-32 with 0 (as zlib.crc32(data, 0)) and CRC-16 with PDFS_CRC16_INIT.
 * No tables in RAM, no allocation; a 256-entry (byte) table of each lives in flash.
 */
#ifndef PDFS_CRC_H
#define PDFS_CRC_H

#include <stddef.h>
#include <stdint.h>

#ifdef __cplusplus
extern "C" {
#endif

#define PDFS_CRC16_INIT ((uint16_t)0xFFFFu)

/* CRC-32 (IEEE) of len bytes, continuing from crc (0 for a fresh start). */
uint32_t pdfs_crc32_update(uint32_t crc, const void *data, size_t len);

/* CRC-32 (IEEE) of a whole buffer. */
static inline uint32_t pdfs_crc32(const void *data, size_t len)
{
    return pdfs_crc32_update(0u, data, len);
}

/* CRC-16/CCITT-FALSE of len bytes, continuing from crc (PDFS_CRC16_INIT to start). */
uint16_t pdfs_crc16_ccitt_update(uint16_t crc, const void *data, size_t len);

/* CRC-16/CCITT-FALSE of a whole buffer. */
static inline uint16_t pdfs_crc16_ccitt(const void *data, size_t len)
{
    return pdfs_crc16_ccitt_update(PDFS_CRC16_INIT, data, len);
}

#ifdef __cplusplus
}
#endif

#endif /* PDFS_CRC_H */
