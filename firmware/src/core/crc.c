/* CRC-32 (IEEE) and CRC-16/CCITT-FALSE, nibble-table implementations. See pdfs/crc.h. */
#include "pdfs/crc.h"

/* crc32_nibble[i] = CRC-32 register after shifting nibble i through, reflected poly. */
static const uint32_t crc32_nibble[16] = {
    0x00000000u, 0x1DB71064u, 0x3B6E20C8u, 0x26D930ACu,
    0x76DC4190u, 0x6B6B51F4u, 0x4DB26158u, 0x5005713Cu,
    0xEDB88320u, 0xF00F9344u, 0xD6D6A3E8u, 0xCB61B38Cu,
    0x9B64C2B0u, 0x86D3D2D4u, 0xA00AE278u, 0xBDBDF21Cu,
};

/* crc16_nibble[i] = i << 12 pushed through poly 0x1021, MSB first. */
static const uint16_t crc16_nibble[16] = {
    0x0000u, 0x1021u, 0x2042u, 0x3063u, 0x4084u, 0x50A5u, 0x60C6u, 0x70E7u,
    0x8108u, 0x9129u, 0xA14Au, 0xB16Bu, 0xC18Cu, 0xD1ADu, 0xE1CEu, 0xF1EFu,
};

uint32_t pdfs_crc32_update(uint32_t crc, const void *data, size_t len)
{
    const uint8_t *p = (const uint8_t *)data;
    crc = ~crc;
    while (len-- > 0u) {
        crc ^= *p++;
        crc = (crc >> 4) ^ crc32_nibble[crc & 0x0Fu];
        crc = (crc >> 4) ^ crc32_nibble[crc & 0x0Fu];
    }
    return ~crc;
}

uint16_t pdfs_crc16_ccitt_update(uint16_t crc, const void *data, size_t len)
{
    const uint8_t *p = (const uint8_t *)data;
    while (len-- > 0u) {
        crc = (uint16_t)(crc ^ ((uint16_t)*p++ << 8));
        crc = (uint16_t)((uint16_t)(crc << 4) ^ crc16_nibble[crc >> 12]);
        crc = (uint16_t)((uint16_t)(crc << 4) ^ crc16_nibble[crc >> 12]);
    }
    return crc;
}
