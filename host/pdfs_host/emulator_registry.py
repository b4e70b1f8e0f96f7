"""Where a running emulator says which tracker stream belongs to its port.

The emulator (``pdfs emulate``) calls :func:`register` for each port it serves (its pty
path, its ``socket://`` URL); ``pdfs trial --port P`` without ``--tracker`` calls
:func:`lookup` to find the stream. One JSON file per port:

    ${XDG_RUNTIME_DIR:-/tmp}/pdfs-emulator/<sha1 of the port key>.json
    {"port": "/dev/pts/7", "tracker": "udp://127.0.0.1:40123", "pid": 4242}

The port key is ``os.path.realpath(port)`` for a device path (so a symlink to the pty
finds the same entry) and the URL itself for a URL. ``tracker`` is the address the HOST
binds and receives on; the emulator sends its datagrams there. Entries whose process
is gone are stale and ignored (and removed).
"""

from __future__ import annotations

import hashlib
import json
import os
from pathlib import Path


def registry_dir() -> Path:
    base = os.environ.get("XDG_RUNTIME_DIR") or "/tmp"
    return Path(base) / "pdfs-emulator"


def port_key(port: str) -> str:
    return port if "://" in port else os.path.realpath(port)


def entry_path(port: str) -> Path:
    digest = hashlib.sha1(port_key(port).encode("utf-8")).hexdigest()
    return registry_dir() / f"{digest}.json"


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def register(port: str, tracker_url: str | None, pid: int | None = None, kind: str | None = None) -> Path:
    """Record that ``port`` is served by this process (or ``pid``) with ``tracker_url`` (None:
    no tracker, e.g. the board firmware under QEMU; ``kind`` says what serves it).

    Written atomically; returns the file's path (remove it with :func:`unregister`)."""
    path = entry_path(port)
    path.parent.mkdir(parents=True, exist_ok=True)
    doc = {"port": port_key(port), "tracker": tracker_url, "pid": os.getpid() if pid is None else pid}
    if kind:
        doc["kind"] = kind
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    tmp.write_text(json.dumps(doc) + "\n")
    os.replace(tmp, path)
    return path


def unregister(port: str) -> None:
    try:
        entry_path(port).unlink()
    except FileNotFoundError:
        pass


def lookup(port: str) -> dict | None:
    """The registry entry of ``port`` ({"port", "tracker", "pid"}) or None when no live
    emulator registered it."""
    path = entry_path(port)
    try:
        doc = json.loads(path.read_text())
    except (FileNotFoundError, ValueError, OSError):
        return None
    if not isinstance(doc, dict) or not isinstance(doc.get("tracker"), str):
        return None
    pid = doc.get("pid")
    if isinstance(pid, int) and not _alive(pid):
        try:
            path.unlink()
        except OSError:
            pass
        return None
    return doc
