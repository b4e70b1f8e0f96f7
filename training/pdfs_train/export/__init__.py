"""Export: checkpoint -> policy.onnx -> policy_int8.onnx -> blob, C header, test vectors,
manifest, with a parity check at every change of representation (docs/export.md).

Modules (torch is imported only where a checkpoint or the torch policy is touched):
- `checkpoint`: the `pdfs-ckpt-1` checkpoint (save / load / an untrained one for tests).
- `calibration`: calibration and evaluation observations.
- `onnx_export`: torch -> policy.onnx (normalisation and clip in the graph) + parity.
- `quantize`: onnxruntime quantize_static (QDQ int8) with the pinned session settings, and
  the extraction of the blob parameters from the quantized graph.
- `cheader`, `vectors`, `manifest`: the generated files.
- `c_check`: the C kernel built for the host, run on the vectors.
- `pipeline`: all of it, as `pdfs export` runs it.

The NumPy int8 reference and the blob format live in `pdfs_core.artifacts` (torch-free, so
the host uses the same code).
"""

EXPORTER_NAME = "pdfs_train.export"
EXPORTER_VERSION = "1"
