/* The checksum of the serialized FMU-state format (fmu_src/common/fmu_glue.c), written again here, independently
 * of the code under test, so that the tests can forge buffers with a valid checksum: CRC-32 (IEEE 802.3). */
#ifndef STATE_FORMAT_H
#define STATE_FORMAT_H

#include <stddef.h>
#include <stdint.h>

static uint32_t crc32_ieee(const unsigned char *p, size_t n) {
    uint32_t crc = 0xFFFFFFFFu;
    size_t k;
    int bit;
    for (k = 0; k < n; k++) {
        crc ^= p[k];
        for (bit = 0; bit < 8; bit++) crc = (crc >> 1) ^ (0xEDB88320u & (0u - (crc & 1u)));
    }
    return ~crc;
}

#endif
