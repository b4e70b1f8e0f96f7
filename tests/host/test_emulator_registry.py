"""The emulator registry (port -> tracker URL) used for tracker discovery."""

import json
import os
import subprocess
import sys

from pdfs_host import emulator_registry as reg


def test_register_lookup_unregister(tmp_path, isolated_registry):
    port = tmp_path / "pty"
    port.write_text("")
    path = reg.register(str(port), "udp://127.0.0.1:4000")
    assert path.parent == isolated_registry / "pdfs-emulator"
    doc = reg.lookup(str(port))
    assert doc == {"port": os.path.realpath(port), "tracker": "udp://127.0.0.1:4000", "pid": os.getpid()}
    # a symlink to the same pty finds the same entry
    link = tmp_path / "link"
    link.symlink_to(port)
    assert reg.lookup(str(link))["tracker"] == "udp://127.0.0.1:4000"
    reg.unregister(str(port))
    assert reg.lookup(str(port)) is None


def test_urls_are_keys_as_given():
    reg.register("socket://127.0.0.1:5555", "udp://127.0.0.1:4001")
    assert reg.lookup("socket://127.0.0.1:5555")["tracker"] == "udp://127.0.0.1:4001"
    assert reg.lookup("socket://127.0.0.1:5556") is None


def test_stale_entries_are_ignored_and_removed(tmp_path):
    p = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"], capture_output=True, text=True)
    dead_pid = int(p.stdout)
    path = reg.register("/dev/pts/pdfs-test", "udp://127.0.0.1:4002", pid=dead_pid)
    assert json.loads(path.read_text())["pid"] == dead_pid
    assert reg.lookup("/dev/pts/pdfs-test") is None
    assert not path.exists()
