"""`pdfs flash`: put a policy blob on the board over the serial link, and/or build and
upload the firmware with PlatformIO.

Policy path (esptool's discipline): validate the blob completely and compare its spec and
shape with the board's INFO before writing anything; skip when the board already runs it
(unless --force); POLICY_BEGIN / POLICY_CHUNK... / POLICY_COMMIT with a progress bar on
stderr; then HELLO again and verify the CRC and hash the board reports.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import click

from pdfs_host import cli_options as opt
from pdfs_host.console import note
from pdfs_host.errors import EXIT_USAGE, PdfsError
from pdfs_host.protocol import codes
from pdfs_host.protocol import messages as m
from pdfs_host.protocol.codes import ErrorCode
from pdfs_host.protocol.crc import crc32

BOARD_ENV = "blackpill_f411ce"
REPO_ROOT = Path(__file__).resolve().parents[3]
POLICY_HEADER = Path("firmware/src/generated/policy_default.h")


@opt.command("flash", help="Upload a policy blob over the serial link (validated and compared with the board "
                           "before anything is written, verified after), and/or build the board firmware with the "
                           "current policy header and upload it with PlatformIO.")
@opt.port_option()
@click.option("--policy", metavar="FILE", help="policy blob (policy.bin written by `pdfs export`)")
@click.option("--firmware", is_flag=True,
              help=f"build `pio run -e {BOARD_ENV}` and upload it (the board's upload protocol)")
@click.option("--force", is_flag=True, help="upload the policy even when the board already runs it")
def command(**params) -> int:
    return run(opt.as_args(params))


@dataclass
class FlashResult:
    skipped: bool
    size: int
    policy_hash: str
    crc32: int
    seconds: float


def run(args) -> int:
    from pdfs_host.device import Device

    if not args.policy and not args.firmware:
        raise PdfsError("nothing to flash", hint="give --policy FILE and/or --firmware", exit_code=EXIT_USAGE)
    data = None
    if args.policy:
        try:
            data = Path(args.policy).read_bytes()
        except FileNotFoundError:
            raise PdfsError(f"policy blob {args.policy} does not exist",
                            hint="pass the policy.bin written by `pdfs export` (models/policy.bin)") from None
        except OSError as exc:
            raise PdfsError(f"cannot read policy blob {args.policy}: {exc.strerror}",
                            hint="check the path and its permissions") from None
    if args.firmware:
        build_id = flash_firmware(args.port)
        print(f"firmware uploaded to {args.port}: the board reports build {build_id}")
    if data is not None:
        with Device.open(args.port) as dev:
            info = dev.connect()
            res = flash_policy(dev, info, data, source=args.policy, force=args.force)
        if res.skipped:
            print(f"policy {res.policy_hash} (crc32 {res.crc32:08x}) is already active on {args.port}: "
                  f"nothing written (--force uploads anyway)")
        else:
            print(f"flashed policy {res.policy_hash} ({res.size} bytes, crc32 {res.crc32:08x}) to {args.port} "
                  f"in {res.seconds:.1f} s: verified")
    return 0


def check_blob_for_board(data: bytes, info: m.Info, source: str | None = None):
    """Parse and validate the blob against the board's compiled shape, spec and size limit."""
    from pdfs_core.artifacts.blob import parse_blob

    dims = tuple(info.dims[: info.n_layers + 1])
    return parse_blob(data, expected_dims=dims, spec_id=info.spec_id, max_bytes=info.max_policy_bytes,
                      source=source)


MAX_RESUMES = 8  # E_OFFSET resumptions of one upload before giving up
MAX_REASKS = 3   # chunks asked again as new requests, after every try of one went unanswered


def flash_policy(dev, info: m.Info, data: bytes, *, source: str | None = None, force: bool = False,
                 chunk: int = m.MAX_CHUNK, stream=None) -> FlashResult:
    """Upload ``data`` to the board on ``dev`` (after ``dev.connect()`` gave ``info``)."""
    from pdfs_host.device import DeviceNack, NoAnswer
    from pdfs_host.progress import Progress

    from pdfs_host import policy_registry

    parsed = check_blob_for_board(data, info, source=source)  # raises before anything is written
    hash_hex = parsed.policy_hash.hex()
    if source:  # its manifest, for pdfs trial's trained-range check (policy_registry.py)
        policy_registry.remember(source, hash_hex)
    if (not force and info.policy_hash == parsed.policy_hash and info.policy_crc32 == parsed.crc32):
        return FlashResult(True, len(data), hash_hex, parsed.crc32, 0.0)
    if info.state in (codes.State.TRIAL, codes.State.RAMP_DOWN):
        raise PdfsError(f"a trial is running on {dev.port}", hint="wait for it to end before flashing a policy")
    t0 = time.monotonic()
    hint = "the board kept its previous policy; retry, and re-export the blob if it keeps failing"
    dev.request(m.PolicyBegin(size=len(data), crc32=crc32(data)), timeout=1.0, nack_hint=hint)
    bar = Progress(f"flashing {len(data)} bytes", len(data), stream=stream)
    off = 0
    resumes = reasks = 0
    while off < len(data):
        piece = data[off:off + chunk]
        try:
            # a retry (same seq) of a chunk the board took is answered with its ACK again
            dev.request(m.PolicyChunk(offset=off, data=piece), timeout=0.5, nack_hint=hint)
        except NoAnswer:
            # a lossy link lost every try (the chunk or its ACK; a fifth of 200-byte frames at
            # 1e-3 corrupted bytes): ask again as a new request. A board that took the chunk
            # answers E_OFFSET with the offset it expects and the upload resumes there; one that
            # did not takes it now. A board that is gone fails after MAX_REASKS more.
            if reasks >= MAX_REASKS:
                bar.done()
                raise
            reasks += 1
            continue
        except DeviceNack as exc:
            # E_OFFSET's detail is the offset the board expects: resume there (protocol.md)
            expected = exc.nack.detail
            if exc.code != ErrorCode.E_OFFSET or resumes >= MAX_RESUMES or not 0 <= expected <= len(data):
                bar.done()
                raise
            resumes += 1
            off = expected
            continue
        off += len(piece)
        bar.update(off)
    try:
        dev.request(m.PolicyCommit(), timeout=5.0, retries=0, nack_hint=hint)
    except PdfsError as exc:
        if getattr(exc, "code", None) is not None:
            bar.done()
            raise
        # no answer to the commit: the verification below tells whether it took effect
    bar.done(f"flashed {len(data)} bytes, verifying")
    after = dev.connect()
    if after.policy_hash != parsed.policy_hash or after.policy_crc32 != parsed.crc32:
        raise PdfsError(f"verification failed: the board reports policy {after.policy_hash.hex()} crc32 "
                        f"{after.policy_crc32:08x}, the blob is {hash_hex} crc32 {parsed.crc32:08x}",
                        hint="flash again; if it persists the board's flash may be worn (E_FLASH)")
    if after.policy_source != codes.PolicySource.FLASH:
        raise PdfsError("verification failed: the board does not run the flashed policy (source "
                        f"{codes.enum_name(codes.PolicySource, after.policy_source)})",
                        hint="flash again; the stored record may be invalid")
    return FlashResult(False, len(data), hash_hex, parsed.crc32, time.monotonic() - t0)


# --------------------------------------------------------------------------- firmware


def find_pio() -> str:
    cand = Path(sys.executable).with_name("pio")
    if cand.exists():
        return str(cand)
    found = shutil.which("pio") or shutil.which("platformio")
    if not found:
        raise PdfsError("PlatformIO (`pio`) not found", hint="run `bash scripts/setup.sh`")
    return found


def _project_dir() -> Path:
    for root in (Path.cwd(), REPO_ROOT):
        if (root / "platformio.ini").exists():
            return root
    raise PdfsError("no platformio.ini here or in the pdfs checkout",
                    hint="run `pdfs flash --firmware` from the PD-FS repository")


def _probe_board(port: str) -> m.Info | None:
    """The board's INFO if something answers on ``port``, None for a silent (blank) board."""
    from pdfs_host.device import Device

    with Device.open(port) as dev:
        try:
            return dev.connect(attempts=3)
        except PdfsError as exc:
            if "answering" in exc.message or "no valid pdfs frame" in exc.message:
                return None
            if "protocol version" in exc.message or "spec" in exc.message:
                return None  # other firmware: a new build replaces it
            raise


def flash_firmware(port: str) -> str:
    """Build the board env with the current policy header and upload it; returns the new build id."""
    info = _probe_board(port)
    if info is not None and info.is_emulator:
        raise PdfsError(f"{port} is the emulator (build {info.build_id}): it runs the host build of the same "
                        "firmware sources, there is no board firmware to upload",
                        hint="restart `pdfs emulate` to run freshly built sources (`pio run -e emulator`); "
                             "use `pdfs flash --policy` for policies")
    root = _project_dir()
    if not (root / POLICY_HEADER).exists():
        raise PdfsError(f"{POLICY_HEADER} is missing", hint="generate it with `pdfs export`")
    pio = find_pio()
    env = dict(os.environ)
    note(f"building {BOARD_ENV} in {root}", who=None)
    r = subprocess.run([pio, "run", "-d", str(root), "-e", BOARD_ENV], stdout=sys.stderr, stderr=sys.stderr,
                       env=env)
    if r.returncode != 0:
        raise PdfsError(f"the firmware build failed (pio exit {r.returncode})",
                        hint=f"see the compiler output above; `pio run -e {BOARD_ENV}` reproduces it")
    cmd = [pio, "run", "-d", str(root), "-t", "upload", "-e", BOARD_ENV]
    if "://" not in port:
        cmd += ["--upload-port", port]
    note(f"uploading with PlatformIO ({' '.join(cmd[1:])})", who=None)
    r = subprocess.run(cmd, stdout=sys.stderr, stderr=sys.stderr, env=env)
    if r.returncode != 0:
        raise PdfsError(f"the firmware upload failed (pio exit {r.returncode})",
                        hint="check the ST-Link / USB connection and the upload_protocol in platformio.ini; "
                             "for DFU hold BOOT0 while resetting the board")
    from pdfs_host.device import Device
    from pdfs_host.transport import wait_for_port

    wait_for_port(port, 10.0)
    deadline = time.monotonic() + 10.0
    last: PdfsError | None = None
    while time.monotonic() < deadline:
        try:
            with Device.open(port) as dev:
                return dev.connect(attempts=3).build_id
        except PdfsError as exc:
            last = exc
            time.sleep(0.5)
    raise PdfsError(f"the upload finished but the board does not answer on {port}: {last.message if last else ''}",
                    hint="press reset on the board; check that the serial port is the board's")
