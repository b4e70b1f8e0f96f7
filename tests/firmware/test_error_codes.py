"""One error vocabulary: the protocol-visible codes of firmware/include/pdfs/err.h (negated),
the policy loader's codes (err.h's PDFS_E_POLICY_*, defined nowhere else), the host's ErrorCode
(host/pdfs_host/protocol/codes.py), the blob parser's BlobErrorCode and the NACK table of
docs/protocol.md are the same set of (name, value) pairs."""

import re
from pathlib import Path

from pdfs_core.artifacts.blob import BlobErrorCode
from pdfs_host.protocol.codes import ErrorCode

ROOT = Path(__file__).resolve().parents[2]


def _c_enum(path: Path, prefix: str) -> dict[str, int]:
    text = path.read_text()
    return {m.group(1): -int(m.group(2))
            for m in re.finditer(rf"\b{prefix}(E_\w+)\s*=\s*(-\d+)", text)}


def test_err_h_equals_host_codes():
    c = {k: v for k, v in _c_enum(ROOT / "firmware/include/pdfs/err.h", "PDFS_").items() if v < 100}
    host = {e.name: e.value for e in ErrorCode}
    assert c == host


def test_policy_loader_codes_are_protocol_codes():
    c = {k[len("E_POLICY_"):]: v for k, v in _c_enum(ROOT / "firmware/include/pdfs/err.h", "PDFS_").items()
         if k.startswith("E_POLICY_")}
    c = {f"E_{k}": v for k, v in c.items()}
    assert c, "no PDFS_E_POLICY_* found"
    for name, value in c.items():
        assert ErrorCode[f"E_POLICY_{name[2:]}"].value == value
    assert {f"E_{n}": v for n, v in ((b.name, b.value) for b in BlobErrorCode)} == c


def test_protocol_md_table_lists_every_code():
    text = (ROOT / "docs/protocol.md").read_text()
    rows = {m.group(2): int(m.group(1)) for m in re.finditer(r"^\| (\d+) \| `(E_\w+)` \|", text, re.M)}
    assert rows == {e.name: e.value for e in ErrorCode}
    assert all(e.text for e in ErrorCode)


def test_error_codes_are_defined_once():
    """err.h is the one definition: no other firmware header declares an error enum value."""
    for path in sorted((ROOT / "firmware").rglob("*.h")):
        if path.name == "err.h" or ".pio" in path.parts:
            continue
        assert not re.search(r"\bPDFS_\w*E_\w+\s*=\s*-\d+", path.read_text()), f"{path} defines error codes (err.h holds them)"
