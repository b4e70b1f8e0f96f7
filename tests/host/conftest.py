"""Fixtures of the host tests: a protocol test peer on a pty (tests/host/host_peer.py), an
isolated emulator registry, policy blobs and a tiny ONNX host policy built in the test."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))

from host_peer import Peer, PeerConfig  # noqa: E402
from host_support import make_blob  # noqa: E402,F401


@pytest.fixture(autouse=True)
def isolated_registry(tmp_path, monkeypatch):
    """Each test gets its own emulator registry (XDG_RUNTIME_DIR)."""
    d = tmp_path / "xdg"
    d.mkdir()
    monkeypatch.setenv("XDG_RUNTIME_DIR", str(d))
    return d


@pytest.fixture
def make_peer():
    peers = []

    def make(transport="pty", **kw):
        p = Peer(PeerConfig(**kw), transport=transport)
        peers.append(p)
        return p

    yield make
    for p in peers:
        p.close()


@pytest.fixture
def blob_file(tmp_path):
    p = tmp_path / "policy.bin"
    p.write_bytes(make_blob(0))
    return p
