"""The pdfs-policy v1 blob in Python (core/pdfs_core/artifacts/blob.py), torch-free: round
trip, and every corruption refused with the firmware's error code and a message naming it.
Runs on the shipped models/policy.bin."""

from __future__ import annotations

import re
import struct
import zlib

import numpy as np
import pytest

from pdfs_core.artifacts import blob as B
from pdfs_core.artifacts.blob import BlobError, BlobErrorCode, load_blob_file, pack_blob, parse_blob, seal
from pdfs_host.errors import PdfsError


@pytest.fixture(scope="module")
def shipped(repo_root) -> bytes:
    return (repo_root / "models/policy.bin").read_bytes()


def reseal(data: bytes) -> bytes:
    return seal(data[:-4])


def refused(data: bytes, **kwargs) -> BlobError:
    with pytest.raises(BlobError) as info:
        parse_blob(data, **kwargs)
    return info.value


def test_round_trip_is_byte_identical(shipped):
    parsed = parse_blob(shipped)
    assert parsed.size == len(shipped) == 64 + B.payload_size(B.FIRMWARE_DIMS) + 4
    assert parsed.params.dims == B.FIRMWARE_DIMS
    assert parsed.crc32 == zlib.crc32(shipped[:-4])
    assert pack_blob(parsed.params) == shipped


def test_error_codes_equal_the_firmware_enum(repo_root):
    header = (repo_root / "firmware/include/pdfs/err.h").read_text()
    for code in BlobErrorCode:
        match = re.search(rf"PDFS_E_POLICY_{code.name}\s*=\s*(-\d+)", header)
        assert match, code.name
        assert int(match.group(1)) == -code.value


def test_bad_crc_refused(shipped):
    data = bytearray(shipped)
    data[300] ^= 0x04
    err = refused(bytes(data))
    assert err.code is BlobErrorCode.CRC
    assert "E_POLICY_CRC" in err.message and "computed" in err.message
    assert err.hint and "corrupted" in err.hint


def test_bad_magic_refused(shipped):
    err = refused(reseal(b"PDFX" + shipped[4:]))
    assert err.code is BlobErrorCode.MAGIC and "magic" in err.message
    assert refused(b"\x7fELF" + bytes(100)).code is BlobErrorCode.MAGIC


def test_wrong_version_refused(shipped):
    err = refused(reseal(shipped[:4] + struct.pack("<H", 2) + shipped[6:]))
    assert err.code is BlobErrorCode.VERSION and "version 2" in err.message


def test_wrong_spec_refused(shipped):
    data = reseal(shipped[:8] + b"obs_v2".ljust(16, b"\0") + shipped[24:])
    err = refused(data)
    assert err.code is BlobErrorCode.SPEC and "obs_v2" in err.message and "obs_v1" in err.message
    # and the other way round: a firmware that runs another spec refuses obs_v1
    assert refused(shipped, spec_id="obs_v2").code is BlobErrorCode.SPEC


def test_wrong_shape_refused(shipped):
    params = parse_blob(shipped).params
    # a consistent 12-32-32-3 policy (weights cut down), packed without the firmware check
    small = B.PolicyParams(
        dims=(12, 32, 32, 3), mean=params.mean, inv_std=params.inv_std, clip=params.clip, s_in=params.s_in,
        zp_in=params.zp_in, per_channel=params.per_channel,
        layers=[
            B.LayerParams(l.s_y, l.zp_y, l.mult[:o], l.bias[:o], l.weight[:o, :i], l.s_t, l.zp_t, l.table)
            for l, i, o in zip(params.layers, (12, 32, 32), (32, 32, 3))
        ],
    )
    data = pack_blob(small, validate=False)
    err = refused(data)
    assert err.code is BlobErrorCode.SHAPE and "[12, 32, 32, 3]" in err.message and "[12, 64, 64, 3]" in err.message
    assert parse_blob(data, expected_dims=(12, 32, 32, 3)).params.dims == (12, 32, 32, 3)
    # and pack_blob refuses to write it for this firmware
    with pytest.raises(BlobError) as info:
        pack_blob(small)
    assert info.value.code is BlobErrorCode.SHAPE
    # malformed shape fields
    assert refused(reseal(shipped[:32] + struct.pack("<H", 0) + shipped[34:])).code is BlobErrorCode.SHAPE
    assert refused(reseal(shipped[:36] + struct.pack("<H", 0) + shipped[38:])).code is BlobErrorCode.SHAPE
    assert refused(reseal(shipped[:42] + struct.pack("<H", 5) + shipped[44:])).code is BlobErrorCode.SHAPE


def test_truncated_refused(shipped):
    for cut in (1, 4, 100, len(shipped) - 64, len(shipped) - 10):
        err = refused(shipped[:-cut])
        assert err.code is BlobErrorCode.TRUNCATED, cut
    assert refused(shipped + b"\0\0\0\0").code is BlobErrorCode.TRUNCATED
    bad_p = shipped[:48] + struct.pack("<I", B.payload_size(B.FIRMWARE_DIMS) - 4) + shipped[52:]
    err = refused(reseal(bad_p))
    assert err.code is BlobErrorCode.TRUNCATED and "payload size" in err.message
    assert refused(b"PD").code is BlobErrorCode.TRUNCATED


def test_too_large_refused(shipped):
    err = refused(shipped + bytes(B.MAX_BYTES))
    assert err.code is BlobErrorCode.TOO_LARGE and str(B.MAX_BYTES) in err.message
    assert refused(shipped, max_bytes=1024).code is BlobErrorCode.TOO_LARGE


def _with_float(data: bytes, offset: int, value: float) -> bytes:
    return reseal(data[:offset] + struct.pack("<f", value) + data[offset + 4 :])


def test_nan_and_out_of_range_values_refused(shipped):
    d0 = 12
    layer0_m = 64 + 8 * d0 + 12 + 8
    layer1 = 64 + 8 * d0 + 12 + (8 + 8 * 64 + 12 * 64 + 8 + 256)
    cases = {
        "mean[3]": (64 + 12, float("nan")),
        "inv_std[0]": (64 + 4 * d0, 0.0),
        "clip": (64 + 8 * d0, float("inf")),
        "s_in": (64 + 8 * d0 + 4, -1.0),
        "layer 0 M (requantization multiplier)[0]": (layer0_m, float("nan")),
        "layer 1 M (requantization multiplier)[5]": (layer1 + 8 + 4 * 5, float("nan")),
        "layer 1 s_y": (layer1, 0.0),
        "act_gain[2]": (len(shipped) - 8, float("nan")),
    }
    for field, (offset, value) in cases.items():
        err = refused(_with_float(shipped, offset, value))
        assert err.code is BlobErrorCode.VALUE, field
        assert field in err.message, (field, err.message)
    zp = reseal(shipped[: 64 + 8 * d0 + 8] + struct.pack("<i", 300) + shipped[64 + 8 * d0 + 12 :])
    err = refused(zp)
    assert err.code is BlobErrorCode.VALUE and "zp_in" in err.message
    flags = reseal(shipped[:52] + struct.pack("<I", 0x80) + shipped[56:])
    assert refused(flags).code is BlobErrorCode.VALUE


def test_pack_refuses_nan_params(shipped):
    params = parse_blob(shipped).params
    params.layers[2].mult = params.layers[2].mult.copy()
    params.layers[2].mult[1] = np.nan
    with pytest.raises(BlobError) as info:
        pack_blob(params)
    assert info.value.code is BlobErrorCode.VALUE and "layer 2" in info.value.message


def test_load_blob_file_names_the_file(tmp_path, shipped):
    bad = tmp_path / "bad.bin"
    bad.write_bytes(shipped[:-1])
    with pytest.raises(BlobError) as info:
        load_blob_file(bad)
    assert str(bad) in info.value.message and info.value.code is BlobErrorCode.TRUNCATED
    with pytest.raises(PdfsError) as missing:
        load_blob_file(tmp_path / "nope.bin")
    assert "does not exist" in missing.value.message
    good = tmp_path / "good.bin"
    good.write_bytes(shipped)
    assert load_blob_file(good).crc32 == parse_blob(shipped).crc32
