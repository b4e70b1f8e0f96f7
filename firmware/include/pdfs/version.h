/* Firmware identity reported in INFO (docs/protocol.md). */
#ifndef PDFS_VERSION_H
#define PDFS_VERSION_H

#define PDFS_FW_MAJOR 1u
#define PDFS_FW_MINOR 0u
#define PDFS_FW_PATCH 0u

/* Set by the build (-DPDFS_BUILD_ID="\"<git short hash>\""); "dev" otherwise. */
#ifndef PDFS_BUILD_ID
#define PDFS_BUILD_ID "dev"
#endif
/* Host builds (simulation HAL: emulator, unit tests) append "-sim". */
#if defined(PDFS_TARGET_HOST)
#define PDFS_BUILD_SUFFIX "-sim"
#else
#define PDFS_BUILD_SUFFIX ""
#endif

#endif /* PDFS_VERSION_H */
