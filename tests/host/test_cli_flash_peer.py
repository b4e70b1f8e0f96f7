"""`pdfs flash` against the protocol test peer."""

import pytest

from host_support import CliPdfs, make_blob
from pdfs_host.device import Device
from pdfs_host.protocol import messages as m

pdfs = CliPdfs()   # `pdfs ARGV` in this process (click CliRunner)


def uploads(peer):
    return [x for x in peer.log.received if isinstance(x, (m.PolicyBegin, m.PolicyChunk, m.PolicyCommit))]


def test_flash_verifies_then_skips_then_forces(make_peer, blob_file):
    peer = make_peer()
    data = blob_file.read_bytes()
    assert pdfs(["flash", "--port", peer.port, "--policy", str(blob_file)]) == 0
    out, err = pdfs.readouterr()
    assert "verified" in out and data[24:32].hex() in out
    assert "flashing" in err                         # progress goes to stderr
    assert peer.policy_blob == data
    chunks = [x for x in uploads(peer) if isinstance(x, m.PolicyChunk)]
    assert b"".join(c.data for c in chunks) == data and all(len(c.data) <= 200 for c in chunks)
    n = len(uploads(peer))

    assert pdfs(["flash", "--port", peer.port, "--policy", str(blob_file)]) == 0
    assert "already active" in pdfs.readouterr().out
    assert len(uploads(peer)) == n                  # nothing written

    assert pdfs(["flash", "--port", peer.port, "--policy", str(blob_file), "--force"]) == 0
    assert len(uploads(peer)) > n


def test_shape_mismatch_is_refused_before_writing(make_peer, tmp_path):
    peer = make_peer(dims=(12, 32, 3))
    blob = tmp_path / "p.bin"
    blob.write_bytes(make_blob(1))
    assert pdfs(["flash", "--port", peer.port, "--policy", str(blob)]) != 0
    err = pdfs.readouterr().err
    assert "E_POLICY_SHAPE" in err and err.count("\n") == 1
    assert uploads(peer) == []


def test_spec_mismatch_is_refused(make_peer, tmp_path):
    # a board on another spec does not even pass the handshake of this pdfs
    peer = make_peer(spec_id="obs_v2")
    blob = tmp_path / "p.bin"
    blob.write_bytes(make_blob(1))
    assert pdfs(["flash", "--port", peer.port, "--policy", str(blob)]) == 1
    assert "obs_v2" in pdfs.readouterr().err and uploads(peer) == []


def test_corrupt_blob_is_refused_before_writing(make_peer, tmp_path):
    peer = make_peer()
    data = bytearray(make_blob(2))
    data[100] ^= 0xFF
    blob = tmp_path / "bad.bin"
    blob.write_bytes(bytes(data))
    assert pdfs(["flash", "--port", peer.port, "--policy", str(blob)]) == 1
    assert "E_POLICY_CRC" in pdfs.readouterr().err
    assert uploads(peer) == []


def test_too_large_for_the_board(make_peer, blob_file):
    peer = make_peer(max_policy_bytes=4096)
    assert pdfs(["flash", "--port", peer.port, "--policy", str(blob_file)]) == 1
    assert "TOO_LARGE" in pdfs.readouterr().err and uploads(peer) == []


def test_lost_chunk_acks_are_retried(make_peer, blob_file):
    from pdfs_host.commands.flash import flash_policy

    peer = make_peer()
    data = blob_file.read_bytes()
    with Device.open(peer.port, reply_timeout=0.2) as dev:
        info = dev.connect()
        peer.cfg.ignore_first = 3      # the board misses POLICY_BEGIN and two chunks: retries recover
        res = flash_policy(dev, info, data)
    assert not res.skipped and peer.policy_blob == data


def test_a_chunk_whose_every_try_is_lost_is_asked_again(make_peer, blob_file, monkeypatch):
    """Every try of one chunk lost (as on a noisy link, where a fifth of the chunks are
    corrupted): the upload asks for it again as a new request and completes."""
    from pdfs_host.commands.flash import flash_policy

    peer = make_peer()
    data = blob_file.read_bytes()
    with Device.open(peer.port, reply_timeout=0.2) as dev:
        info = dev.connect()
        request, chunks = dev.request, []

        def lose_the_second_chunk(msg, **kw):
            if isinstance(msg, m.PolicyChunk):
                chunks.append(msg.offset)
                if len(chunks) == 2:
                    peer.cfg.ignore_first = dev.retries + 1   # the board misses every try
            return request(msg, **kw)

        monkeypatch.setattr(dev, "request", lose_the_second_chunk)
        res = flash_policy(dev, info, data)
    assert not res.skipped and peer.policy_blob == data
    assert chunks[1] == chunks[2] > 0      # the same offset asked again


def test_firmware_against_the_emulator_is_refused(make_peer):
    peer = make_peer()   # build id ends in -sim
    assert pdfs(["flash", "--port", peer.port, "--firmware"]) == 1
    err = pdfs.readouterr().err
    assert "emulator" in err and "testpeer-sim" in err and err.count("\n") == 1


def test_nothing_to_flash():
    assert pdfs(["flash", "--port", "/dev/null"]) == 2
    assert "--policy" in pdfs.readouterr().err


def test_missing_blob_file(make_peer, tmp_path):
    peer = make_peer()
    assert pdfs(["flash", "--port", peer.port, "--policy", str(tmp_path / "none.bin")]) == 1
    assert "does not exist" in pdfs.readouterr().err


def test_the_shipped_policy_blob_flashes(make_peer, repo_root):
    shipped = repo_root / "models" / "policy.bin"
    if not shipped.exists():
        pytest.skip("models/policy.bin not exported yet")
    peer = make_peer()
    assert pdfs(["flash", "--port", peer.port, "--policy", str(shipped)]) == 0
    assert peer.policy_blob == shipped.read_bytes()
    assert "verified" in pdfs.readouterr().out
