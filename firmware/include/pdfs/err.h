/*
 * The firmware's one error vocabulary (littlefs style: negative, one comment each).
 * Values -2..-20 equal the protocol's NACK codes negated (docs/protocol.md), so a command
 * handler turns an error into a NACK with `(uint8_t)(-err)`. host/pdfs_host/protocol/codes.py
 * holds the same codes; tests/firmware/test_error_codes.py checks that the two agree. HAL and driver errors live
 * below -100 and never reach the wire as such (they become E_SENSOR / E_FLASH).
 */
#ifndef PDFS_ERR_H
#define PDFS_ERR_H

#ifdef __cplusplus
extern "C" {
#endif

typedef enum {
    PDFS_OK = 0,
    /* protocol-visible (NACK code = -value) */
    PDFS_E_UNKNOWN_TYPE = -2,   /* no such message type */
    PDFS_E_BAD_LENGTH = -3,     /* payload length wrong for the type */
    PDFS_E_RANGE = -4,          /* a value outside its documented range */
    PDFS_E_STATE = -5,          /* not allowed in the current state */
    PDFS_E_UNKNOWN_PARAM = -6,  /* no parameter with that id */
    PDFS_E_POLICY_MAGIC = -7,   /* blob magic wrong */
    PDFS_E_POLICY_VERSION = -8, /* blob format version or header size unsupported */
    PDFS_E_POLICY_SPEC = -9,    /* blob's observation spec id differs from the firmware's */
    PDFS_E_POLICY_SHAPE = -10,  /* blob's layer count or dims differ from the firmware's */
    PDFS_E_POLICY_CRC = -11,    /* blob CRC-32 wrong, or differs from POLICY_BEGIN's */
    PDFS_E_POLICY_TRUNCATED = -12, /* commit before all bytes arrived, or sizes inconsistent */
    PDFS_E_POLICY_VALUE = -13,  /* a non-finite or out-of-range number in the blob */
    PDFS_E_POLICY_TOO_LARGE = -14, /* blob above PDFS_POLICY_MAX_BYTES */
    PDFS_E_OFFSET = -15,        /* policy chunk not at the next expected offset */
    PDFS_E_FLASH = -16,         /* flash erase/program failed or verify mismatch */
    PDFS_E_SENSOR = -17,        /* a sensor is faulted */
    PDFS_E_PROTO_VERSION = -18, /* frame version not supported */
    PDFS_E_POLICY_HASH = -19,   /* blob's policy hash is not the SHA-256 of its payload */
    PDFS_E_FIX_STALE = -20,     /* SET_ACTION refused: the fix is stale, the last action holds */
    /* HAL / driver level */
    PDFS_E_TIMEOUT = -101,      /* a hardware wait ran into its deadline */
    PDFS_E_NACK = -102,         /* I2C: address or data byte not acknowledged */
    PDFS_E_BUS = -103,          /* I2C: bus error / arbitration lost */
    PDFS_E_ARG = -104,          /* invalid argument (own bug or bad caller input) */
    PDFS_E_DEVICE = -105,       /* the device answered but is not what we expect (WHO_AM_I) */
    PDFS_E_NOSPACE = -106,      /* a buffer lacks room; nothing was written */
    PDFS_E_FRAMING = -107,      /* COBS decode failed or frame length out of bounds */
    PDFS_E_CRC = -108,          /* frame CRC-16 mismatch */
} pdfs_err_t;

#if defined(__GNUC__)
#define PDFS_MUST_CHECK __attribute__((warn_unused_result))
#else
#define PDFS_MUST_CHECK
#endif

#define PDFS_STATIC_ASSERT(cond, msg) _Static_assert(cond, msg)

#ifdef __cplusplus
}
#endif
#endif /* PDFS_ERR_H */
