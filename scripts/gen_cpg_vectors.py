#!/usr/bin/env python3
"""Writes spec/vectors/cpg_v1.json: the shared cpg_v1 test vectors (docs/contracts.md section 3)
from the NumPy reference `plant/pdfs_plant/cpg.py`. The firmware's CPG tests replay
the events and compare every sample (tolerance 1e-4 rad; C runs float32).

    python scripts/gen_cpg_vectors.py            # write
    python scripts/gen_cpg_vectors.py --check    # exit 1 if the file is not what this writes
"""

from __future__ import annotations

import argparse
import hashlib
import json
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path[:0] = [str(ROOT / "core"), str(ROOT / "plant")]

from pdfs_plant import cpg as cpg_mod  # noqa: E402

OUT = ROOT / "spec" / "vectors" / "cpg_v1.json"


def build() -> str:
    src = Path(cpg_mod.__file__).read_bytes()
    doc = {
        "spec": "cpg_v1",
        "generator": "scripts/gen_cpg_vectors.py",
        "source": "plant/pdfs_plant/cpg.py",
        "source_sha256": hashlib.sha256(src).hexdigest(),
        "contract": "docs/contracts.md section 3",
        "dt": cpg_mod.CPG_DT,
        "a": cpg_mod.CPG_A,
        "a_stop": cpg_mod.CPG_A_STOP,
        "W": cpg_mod.CPG_W,
        "lag": cpg_mod.LAG,
        "tolerance_rad": 1e-4,
        "sample_every": 10,
        "rules": [
            "each step: nu, r, b: xdot += dt*a*(a/4*(X-x) - xdot); x += dt*xdot (r, b use a_stop while stopping)",
            "then phases, Jacobi, with the new nu: phi_i += dt*(2*pi*nu + sum_j W*sin(phi_j - phi_i - psi_ij)), psi_{i,i-1} = +pi/3, psi_{i-1,i} = -pi/3",
            "then if phi_0 >= 2*pi: phi_i -= 2*pi for all i, wrapped, a queued gait becomes the target (and stopping ends)",
            "theta_i = b + r*sin(phi_i); initial state all zero, phi_i = -i*pi/3",
            "gaits are clamped to F 1..5 Hz, A 10..30 deg, |B| <= 10 deg; NaN -> lower bound (B: 0)",
            "queue: at rest (R == 0, r < 1e-3, |rdot| < 1e-3) the target at once, else pending (replaces any pending)",
            "apply: the target at once, pending dropped; stop: R = B = 0, stopping, pending dropped, nu kept",
            "an event with step k is issued after k steps (before step k+1); a sample with step k is the state after k steps; wraps lists the step counts k at which step k wrapped",
            "JSON has no NaN: a gait value 'nan' is a NaN input",
        ],
        "scenarios": cpg_mod.Cpg.reference_vectors(sample_every=10),
    }
    # one sample per line: small diffs, still plain JSON
    scen = doc.pop("scenarios")
    head = json.dumps(doc, indent=1)[:-2]
    parts = []
    for sc in scen:
        samples = sc.pop("samples")
        body = json.dumps(sc, separators=(",", ":"))[:-1]
        lines = ",\n    ".join(json.dumps(x, separators=(",", ":")) for x in samples)
        parts.append(f'  {body},"samples":[\n    {lines}\n  ]}}')
    return head + ',\n "scenarios": [\n' + ",\n".join(parts) + "\n ]\n}\n"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--check", action="store_true", help="compare instead of writing")
    args = ap.parse_args(argv)
    text = build()
    if args.check:
        if not OUT.exists() or OUT.read_text() != text:
            print(f"{OUT.relative_to(ROOT)} is stale: run scripts/gen_cpg_vectors.py", file=sys.stderr)
            return 1
        return 0
    OUT.parent.mkdir(parents=True, exist_ok=True)
    OUT.write_text(text)
    print(f"wrote {OUT.relative_to(ROOT)}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
