"""`pdfs export CHECKPOINT --out DIR`: a trained checkpoint -> every policy artifact, with a
parity check at every change of representation (docs/export.md).

Writes policy.onnx, policy_int8.onnx, policy.bin, vectors.json, policy_default.h and
manifest.json into DIR (policy_default.h to --header instead where asked, and the C test
vectors to --vectors-header), but only when every check passed. Progress and the figure of each check go to
stderr; the summary (or with --json one JSON document) to stdout.

Needs torch (the checkpoint is a torch file): `pip install -e '.[train]'`.
"""

from __future__ import annotations

import json
from pathlib import Path

import click

from pdfs_host import cli_options as opt
from pdfs_host.errors import PdfsError

SUMMARY_KEYS = (
    "vectors",
    "parity_inputs",
    "onnx_vs_torch_max_abs",
    "onnx_vs_torch_max_ulps",
    "int8_ref_vs_ort_mismatches",
    "c_vs_ref_mismatches",
    "c_vs_ref_bulk_mismatches",
    "int8_vs_float_action_max_abs",
    "int8_vs_float_action_mean_abs",
    "per_channel",
    "onnxruntime",
    "ort_opt_level",
    "policy_hash",
    "blob_crc32",
    "untrained",
)


@opt.command("export", help=__doc__.split("\n\n")[0] + "\n\nCHECKPOINT: a pdfs-ckpt-1 checkpoint (.pt) written by training.")
@click.argument("checkpoint", metavar="CHECKPOINT")
@click.option("--out", required=True, metavar="DIR", help="folder for the artifacts (e.g. models)")
@opt.json_option("every figure")
@click.option("--vectors", type=int, default=128, metavar="N", help="number of test vectors (default 128)")
@click.option("--header", type=opt.PATH, metavar="PATH",
              help="write policy_default.h here instead of into DIR (firmware/src/generated/policy_default.h)")
@click.option("--vectors-header", type=opt.PATH, metavar="PATH",
              help="write the C test vectors here (firmware/test/vectors/policy_vectors.h)")
@click.option("--calibration", type=opt.PATH, metavar="NPY",
              help="calibration observations, float [N, 12] raw obs_v1 features")
@click.option("--per-channel", type=click.Choice(("auto", "on", "off")), default="auto",
              help="per-channel weight scales: auto (keep whichever gives the lower int8 error; default), on, off")
@click.option("--parity-inputs", type=int, default=100_000, metavar="N",
              help="inputs of the parity checks (default 100000)")
@opt.seed_option("seed of the calibration, parity and vector draws (default 0)")
def command(**params) -> int:
    return run(opt.as_args(params))


def _load_pipeline():
    try:
        import torch  # noqa: F401
    except ImportError:
        raise PdfsError("pdfs export needs torch to read the checkpoint", hint="pip install -e '.[train]'") from None
    torch.set_num_threads(1)
    from pdfs_train.export import pipeline

    return pipeline


def _print_summary(report: dict, ok: bool, as_json: bool) -> None:
    if as_json:
        print(json.dumps(dict(report, ok=ok), indent=2, sort_keys=True))
        return
    for key in SUMMARY_KEYS:
        if key in report:
            print(f"{key}: {report[key]}")


def run(args) -> int:
    pipeline = _load_pipeline()
    command = pipeline.command_line(_reconstruct(args))
    opts = pipeline.ExportOptions(
        out_dir=Path(args.out),
        header=args.header,
        vectors_header=args.vectors_header,
        n_vectors=args.vectors,
        n_parity=args.parity_inputs,
        per_channel=args.per_channel,
        calibration=args.calibration,
        seed=args.seed,
        command=command,
    )
    try:
        report = pipeline.export(args.checkpoint, opts)
    except pipeline.ExportCheckError as exc:
        _print_summary(exc.report, False, args.json)
        raise
    _print_summary(report, True, args.json)
    return 0


def _reconstruct(args) -> list[str]:
    """The command line of these arguments, normalised (for the manifest and headers:
    the same export gives the same bytes however the options were spelled)."""
    out = [str(args.checkpoint), "--out", str(args.out)]
    if args.vectors != 128:
        out += ["--vectors", str(args.vectors)]
    for flag, value in (("--header", args.header), ("--vectors-header", args.vectors_header), ("--calibration", args.calibration)):
        if value is not None:
            out += [flag, str(value)]
    if args.per_channel != "auto":
        out += ["--per-channel", args.per_channel]
    if args.parity_inputs != 100_000:
        out += ["--parity-inputs", str(args.parity_inputs)]
    if args.seed != 0:
        out += ["--seed", str(args.seed)]
    return out
