"""Policy artifacts, torch-free (NumPy only): shared by the host (`pdfs flash`, `pdfs doctor`)
and the exporter (pdfs_train.export).

- `blob`: the `pdfs-policy v1` binary blob (docs/contracts.md section 6): build, parse,
  validate. `pdfs flash` validates with it before writing anything to the board; the
  firmware (`firmware/src/core/policy.c`) applies the same checks in the same order and
  returns the same error codes.
- `int8_reference`: the NumPy int8 reference of the quantized policy, run on the parameters
  a blob holds (the same numbers the C kernel reads).
"""

from pdfs_core.artifacts.blob import (  # noqa: F401
    BlobError,
    BlobErrorCode,
    LayerParams,
    ParsedBlob,
    PolicyParams,
    load_blob_file,
    pack_blob,
    parse_blob,
)
