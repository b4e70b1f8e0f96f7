"""pdfs_core: what every part of pdfs shares, with no torch and no MuJoCo (NumPy at most).

- `spec`: the versioned specs obs_v1, act_v1 (its mapping is also the source of the
  firmware's `firmware/include/pdfs/act_v1.h`, scripts/gen_act_v1_header.py), cpg_v1, and the
  surrogate's state fields;
- `errors`: `PdfsError`, the one error type;
- `seeding`: `derive_seed`, the one seeding path;
- `artifacts`: the pdfs-policy v1 blob, the int8 reference and its bounds, and the
  onnxruntime exactness check (onnxruntime imported only inside its functions);
- `cpu_features`: the CPU's int8 features and model name;
- `cbuild`: the build cache of the C kernels (the plant's step loop, the PPO update).

The host (`pdfs_host`), the plant (`pdfs_plant`) and the training (`pdfs_train`) import this
package; it imports none of them (tests/test_import_direction.py).
"""
