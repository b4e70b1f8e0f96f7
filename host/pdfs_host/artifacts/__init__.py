"""The former home of the artifact code, now `pdfs_core.artifacts` (the blob format, the int8
reference and bounds, the onnxruntime check): kept as an alias so that existing imports and
`python -m pdfs_host.artifacts.ort_check MODEL BLOB -n N` (issue 11's published command) keep
working. blob, int8_bounds and int8_reference are the same module objects as their pdfs_core
originals; ort_check.py here runs pdfs_core's. New code imports pdfs_core.artifacts."""

import sys

from pdfs_core import artifacts as _core
from pdfs_core.artifacts import *  # noqa: F401,F403
from pdfs_core.artifacts import blob, int8_bounds, int8_reference

for _m in (blob, int8_bounds, int8_reference):
    sys.modules[f"{__name__}.{_m.__name__.rsplit('.', 1)[1]}"] = _m

__all__ = getattr(_core, "__all__", [])
