"""The device object against a real peer over a pty and over socket://."""

import threading

import pytest

from pdfs_host.device import Device, DeviceNack
from pdfs_host.errors import PdfsError
from pdfs_host.protocol import messages as m
from pdfs_host.protocol.codes import ErrorCode
from pdfs_host.protocol.framing import PROTOCOL_VERSION


def test_handshake_over_pty(make_peer):
    peer = make_peer()
    with Device.open(peer.port) as dev:
        info = dev.connect()
        assert info.build_id == "testpeer-sim" and info.is_emulator
        assert info.spec_id == "obs_v1" and info.dims == (12, 64, 64, 3)
        assert dev.accel_lsb_per_g() == 16384 and dev.gyro_lsb_per_dps_x10() == 1310


def test_handshake_over_socket_url(make_peer):
    peer = make_peer(transport="tcp")
    with Device.open(peer.port) as dev:
        assert dev.connect().proto_version == PROTOCOL_VERSION == 2


def test_handshake_retries_when_the_first_frames_are_missed(make_peer):
    peer = make_peer(ignore_first=3)   # the board missed the delimiter and two HELLOs
    with Device.open(peer.port) as dev:
        assert dev.connect().build_id == "testpeer-sim"
    # the peer saw only the later HELLOs: the handshake retried until one was answered
    assert [type(x) for x in peer.log.received][:1] == [m.Hello]


def test_no_board_answering_is_one_clear_error(make_peer):
    peer = make_peer(answer=False)
    with Device.open(peer.port) as dev:
        with pytest.raises(PdfsError, match="no board answering") as e:
            dev.connect(attempts=2, timeout=0.1)
    assert "pdfs flash --firmware" in e.value.hint


def test_wrong_protocol_version_in_info(make_peer):
    peer = make_peer(proto_version=3)
    with Device.open(peer.port) as dev:
        with pytest.raises(PdfsError, match="protocol version 3"):
            dev.connect()


def test_a_protocol_v1_board_is_refused_clearly(make_peer):
    # a board of the old protocol: its frames carry ver 1 and it NACKs ours (in v1 frames)
    peer = make_peer(proto_version=1, wire_version=1)
    with Device.open(peer.port) as dev:
        with pytest.raises(PdfsError, match="sends protocol version 1 frames, this pdfs speaks 2") as e:
            dev.connect(attempts=2, timeout=0.2)
    assert "pdfs flash --firmware" in e.value.hint


def test_wrong_spec(make_peer):
    peer = make_peer(spec_id="obs_v9")
    with Device.open(peer.port) as dev:
        with pytest.raises(PdfsError, match="obs_v9"):
            dev.connect()


def test_nack_raises_with_the_error_text(make_peer):
    peer = make_peer()
    with Device.open(peer.port) as dev:
        dev.connect()
        with pytest.raises(DeviceNack) as e:
            dev.request(m.SetGait(freq_mhz=9000, amp_cdeg=2000, bias_cdeg=0))
        assert e.value.code == ErrorCode.E_RANGE
        assert "E_RANGE" in e.value.message and "SET_GAIT" in e.value.message


def test_reader_dispatches_telemetry_and_counts_nothing_lost(make_peer):
    peer = make_peer(speed=2.0)
    got = []
    done = threading.Event()

    def listener(msg, seq, t):
        if isinstance(msg, m.Telemetry):
            got.append(msg)
            if len(got) >= 100:
                done.set()

    with Device.open(peer.port) as dev:
        dev.add_listener(listener)
        dev.connect()
        assert done.wait(5)
        seqs = [t.tel_seq for t in got]
        assert seqs == list(range(seqs[0], seqs[0] + len(seqs)))
        assert dev.stats.lost_frames == 0 and dev.stats.crc_errors == 0 and dev.stats.telemetry_lost == 0


def test_corruption_is_counted_and_never_delivered(make_peer):
    peer = make_peer(speed=4.0, corrupt_rate=3e-3, seed=5)
    got = []
    done = threading.Event()

    def listener(msg, seq, t):
        if isinstance(msg, m.Telemetry):
            got.append(msg)
            if len(got) >= 300:
                done.set()

    with Device.open(peer.port) as dev:
        dev.add_listener(listener)
        dev.connect(attempts=10)
        assert done.wait(10)
        s = dev.stats
        assert s.corrupted_frames > 0
        seqs = [t.tel_seq for t in got]
        corrupted = {q for q in peer.log.corrupted_tel_seqs if seqs[0] <= q <= seqs[-1]}
        assert corrupted, "the peer corrupted no telemetry in the window"
        # nothing corrupt came out ...
        assert not corrupted & set(seqs)
        assert all(t.accel == (0, 0, 16384) and t.bus_mv == 7400 for t in got)
        # ... and every gap was counted: delivered + lost = the span of tel_seq
        assert s.telemetry_lost == (seqs[-1] - seqs[0] + 1) - len(seqs)
        assert s.telemetry_lost >= len(corrupted)
        assert s.lost_frames >= s.telemetry_lost


def test_lost_connection_is_a_clear_error(make_peer):
    peer = make_peer()
    dev = Device.open(peer.port)
    try:
        dev.connect()
        peer.close()
        with pytest.raises(PdfsError, match="lost the connection|did not answer"):
            for _ in range(5):
                dev.request(m.Ping(), timeout=0.2, retries=0)
    finally:
        dev.close()
