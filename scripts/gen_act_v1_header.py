#!/usr/bin/env python3
"""Writes firmware/include/pdfs/act_v1.h, the firmware's act_v1 mapping and ranges, from the one
definition `core/pdfs_core/spec/act_v1.py` (`act_v1.c_header()`).

    python scripts/gen_act_v1_header.py            # write
    python scripts/gen_act_v1_header.py --check    # exit 1 if the committed header is stale
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "core"))

from pdfs_core.spec import act_v1  # noqa: E402


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--check", action="store_true", help="exit 1 if the header is not what this writes")
    ap.add_argument("--root", type=Path, default=ROOT, help="checkout to write into (default: this one)")
    args = ap.parse_args(argv)
    out = args.root / act_v1.HEADER_PATH
    text = act_v1.c_header()
    if args.check:
        have = out.read_bytes() if out.exists() else b""
        if have != text.encode():
            print(f"gen_act_v1_header: {out} is stale or missing: run python {act_v1.GENERATOR}", file=sys.stderr)
            return 1
        return 0
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_bytes(text.encode())
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
