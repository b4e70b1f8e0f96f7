"""The manifests of the policies this host has flashed, found again by the hash a board reports.

`pdfs flash --policy DIR/policy.bin` keeps the `manifest.json` beside the blob (the one `pdfs
export` wrote with it, when its policy hash is the blob's) as `<cache>/pdfs/policies/<hash>.json`;
`pdfs trial` asks the board for its policy hash (INFO) and reads that policy's manifest back from
here, or from the repository's shipped manifests (`models/manifest.json`, the policy every board
build carries as its default, and `models/tank/manifest.json`, the whole-tank policy, which a
board may hold flashed from another host). What it uses: the `trained_tasks`
(pdfs_core.spec.trained_tasks).
"""

from __future__ import annotations

import json
import os
from pathlib import Path

_MODELS = Path(__file__).resolve().parents[2] / "models"
SHIPPED_MANIFESTS = (_MODELS / "manifest.json", _MODELS / "tank" / "manifest.json")


def registry_dir() -> Path:
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return Path(base) / "pdfs" / "policies"


def _read(path: Path) -> dict | None:
    try:
        doc = json.loads(path.read_text())
    except (OSError, ValueError):
        return None
    return doc if isinstance(doc, dict) else None


def _hash_of(doc: dict) -> str | None:
    policy = doc.get("policy")
    h = policy.get("hash") if isinstance(policy, dict) else None
    return h.lower() if isinstance(h, str) else None


def remember(blob_path: str | Path, policy_hash: str) -> Path | None:
    """Keeps the manifest beside `blob_path` under the policy's hash, when there is one and it
    names this policy; returns where it went (None: nothing to keep). Never fails a flash: a
    cache that cannot be written only loses the trial's range warning."""
    doc = _read(Path(blob_path).resolve().parent / "manifest.json")
    if doc is None or _hash_of(doc) != policy_hash.lower():
        return None
    dest = registry_dir() / f"{policy_hash.lower()}.json"
    try:
        dest.parent.mkdir(parents=True, exist_ok=True)
        tmp = dest.with_suffix(".json.tmp")
        tmp.write_text(json.dumps(doc, indent=2) + "\n")
        os.replace(tmp, dest)
    except OSError:
        return None
    return dest


def manifest_beside(path: str | Path, sha256: str) -> dict | None:
    """The `manifest.json` beside an exported file (e.g. the host policy's .onnx) when it lists
    that file with this SHA-256 (hex), else None: a manifest of other artifacts says nothing."""
    path = Path(path)
    doc = _read(path.resolve().parent / "manifest.json")
    arts = doc.get("artifacts") if doc is not None else None
    if not isinstance(arts, list):
        return None
    ok = any(isinstance(a, dict) and a.get("path") == path.name and a.get("sha256") == sha256.lower() for a in arts)
    return doc if ok else None


def lookup(policy_hash: str) -> dict | None:
    """The manifest of the policy with this hash (hex), or None when this host does not know it."""
    h = policy_hash.lower()
    for path in (registry_dir() / f"{h}.json", *SHIPPED_MANIFESTS):
        doc = _read(path)
        if doc is not None and _hash_of(doc) == h:
            return doc
    return None
