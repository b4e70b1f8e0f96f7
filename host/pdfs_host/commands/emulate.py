"""`pdfs emulate`: the hardware-in-the-loop emulator behind a virtual serial port."""

from __future__ import annotations

import os
import signal
from pathlib import Path

import click

from pdfs_host import cli_options as opt
from pdfs_host.console import note
from pdfs_host.errors import PdfsError

DESCRIPTION = """\
Runs the fish's firmware (its own C code, built for the host with the simulation HAL:
libpdfs_fw.so, built on demand with `pio run -e emulator`) in lockstep with the reference
plant (MuJoCo), behind a raw pseudo-terminal that `pdfs ... --port PATH` opens like the
board's serial port. It prints the port path on stdout and runs until stopped (Ctrl-C,
SIGTERM). It also plays the tank's tracker: UDP lines `t x y yaw` sent to an address it
publishes for `pdfs trial`, which finds it by itself when --tracker is not given.

Virtual time runs as fast as the machine allows, bounded so that the host's wall-clock
latencies do not turn into virtual silences (see docs/emulator.md, "co-simulation"), or
paced to real time with --realtime. The policy sector of the board's flash persists in a
file across runs (--flash).

With --qemu it runs the exact board build (firmware.elf) under qemu-system-arm instead
(docs/firmware.md): the options --elf, --icount and --qemu-log go with it.
"""

EPILOG_TAIL = """

FLOW: the plant's flow perturbations (pdfs_plant.FlowSpec; docs/plant.md), a comma
list of: inflow=U (mean current, m/s, towards -x), lateral=F[:AMP] (wave-maker, Hz, m/s),
gust=FRAC[:PERIOD] (random gusts of +-FRAC of the inflow), jet=T0:DUR[:SPEED[:X0:WIDTH]] (a
cross-flow jet; T0 in seconds of the emulator's virtual time since it started; with X0:WIDTH a
plume across the tank at x = X0 m, WIDTH m wide, felt at the fish's head). Example:
`lateral=0.2,gust=0.2,jet=3:1.5,inflow=0.05`.

Counts of every injected fault are printed on stderr at exit and kept in the status file
(--status, JSON, rewritten every 0.5 s).

examples:
  pdfs emulate --port-file /tmp/fish.port &
  pdfs trial --port "$(cat /tmp/fish.port)" --log run.csv --target 1.0 --horizon 10
  pdfs emulate --faults corrupt=1e-3,drop=1e-4,stall=5:2,imu_fail=8,reset=12 --seed 3
"""


def _epilog() -> str:
    from pdfs_host.emulator.faults import SPEC_HELP

    return opt.verbatim("FAULTS: " + SPEC_HELP + EPILOG_TAIL)


@opt.command("emulate", help=DESCRIPTION, epilog=_epilog())
@click.option("--port-file", type=opt.PATH, metavar="FILE",
              help="also write the port path to FILE (once the emulator is ready)")
@click.option("--realtime", is_flag=True, help="pace virtual time to the wall clock")
@click.option("--faults", metavar="SPEC", default="", help="faults to inject (grammar below)")
@click.option("--flow", metavar="SPEC", default=None, help="the plant's flow perturbations (below)")
@click.option("--plant", type=opt.PATH, metavar="FILE", default=None,
              help="PlantParams overrides TOML (e.g. the fish `pdfs plant fit` wrote; docs/plant.md)")
@opt.seed_option("seed of everything random (plant, sensors, tracker, faults); default 0")
@click.option("--tcp", type=int, metavar="PORT", default=None,
              help="also serve the UART on a TCP socket (pyserial URL socket://127.0.0.1:PORT)")
@click.option("--bind", default="127.0.0.1", metavar="ADDR",
              help="address of the TCP socket (default 127.0.0.1: loopback only)")
@click.option("--tracker", metavar="URL", default=None,
              help="send the tracker stream to this udp://HOST:PORT (default: a free port on 127.0.0.1, "
                   "published for `pdfs trial`)")
@click.option("--flash", type=opt.PATH, metavar="FILE", default=None,
              help="file that holds the board's flash policy sector (default ~/.cache/pdfs/emulator-flash.bin)")
@click.option("--volatile-flash", is_flag=True, help="keep the flash in memory only")
@click.option("--baud", type=int, metavar="B", default=None,
              help="UART rate; the rate is part of the firmware build: a non-default rate builds a "
                   "variant library (default: the firmware's 115200)")
@click.option("--status", type=opt.PATH, metavar="FILE", default=None,
              help="write the status (counts, times, trial, faults) as JSON to FILE")
@click.option("--tx-capture", type=opt.PATH, metavar="FILE", default=None,
              help="record every byte the board sent (before injected faults) to FILE")
@click.option("--lookahead-ms", type=float, default=250.0, metavar="MS",
              help="fast mode: virtual time may run this far past the host's last byte (default 250)")
@click.option("--chunk-ms", type=int, default=5, metavar="MS",
              help="lockstep chunk of virtual time, 1..5 ms (default 5, one servo frame)")
@click.option("--quiet", is_flag=True, help="no event lines on stderr")
@click.option("--qemu", is_flag=True,
              help="run the exact board build (firmware.elf) under qemu-system-arm instead of the HIL emulator; "
                   "same port, same commands (no plant: the sensors are absent, as QEMU models no I2C)")
@click.option("--elf", type=opt.PATH, metavar="FILE", default=None,
              help="with --qemu: the board ELF (default .pio/build/blackpill_f411ce/firmware.elf, built when "
                   "missing)")
@click.option("--icount", type=int, metavar="N", default=None,
              help="with --qemu: QEMU -icount shift=N,sleep=off: repeatable instruction timing")
@click.option("--qemu-log", type=opt.PATH, metavar="FILE", default=None, help="with --qemu: QEMU's own output to FILE")
def command(**params) -> int:
    return run(opt.as_args(params))


def _stop_on_signals():
    """A should_stop() that turns true at SIGINT, SIGTERM or SIGHUP."""
    stop = {"flag": False}

    def _stop(signum, frame):
        stop["flag"] = True

    for sig in (signal.SIGINT, signal.SIGTERM, signal.SIGHUP):
        signal.signal(sig, _stop)
    return lambda: stop["flag"]


def _clear_port_file(path: Path | None) -> None:
    """A stale FILE from an earlier run must not look like "ready" while this one starts."""
    if path is None:
        return
    try:
        path.unlink()
    except FileNotFoundError:
        pass
    except OSError as exc:
        raise PdfsError(f"cannot replace --port-file {path}: {exc.strerror}") from None


def _write_port_file(path: Path | None, port: str) -> None:
    """Written atomically, once the port is ready."""
    if path is not None:
        tmp = Path(f"{path}.tmp{os.getpid()}")
        tmp.write_text(port + "\n")
        os.replace(tmp, path)


HIL_ONLY = (("faults", ""), ("flow", None), ("plant", None), ("realtime", False), ("tracker", None), ("flash", None),
            ("volatile_flash", False), ("baud", None), ("status", None), ("tx_capture", None))


def run_qemu(args) -> int:
    """`pdfs emulate --qemu`: the board ELF under QEMU behind a pty (and --tcp), registered."""
    from pdfs_host import emulator_registry as registry
    from pdfs_host.emulator import qemu_board
    from pdfs_host.emulator.pty_port import PtyPort, TcpPort

    for name, default in HIL_ONLY:
        if getattr(args, name) != default:
            raise PdfsError(f"--{name.replace('_', '-')} does not apply to --qemu",
                            hint="QEMU runs the board firmware alone: no plant, tracker, flow or injected faults")
    if args.elf is None:
        elf = qemu_board.default_elf()
        if not elf.is_file():
            elf = qemu_board.build_elf(quiet=args.quiet)
    else:
        elf = args.elf
    qemu_board.check_board_elf(elf)
    qemu_board.qemu_path()
    if args.icount is not None and not 0 <= args.icount <= 10:
        raise PdfsError(f"--icount {args.icount}: must be 0..10")
    _clear_port_file(args.port_file)
    should_stop = _stop_on_signals()
    ports, registered = [], []
    board = None
    try:
        t0 = __import__("time").monotonic()
        board = qemu_board.QemuBoard(elf, icount=args.icount, log_path=args.qemu_log)
        pty = PtyPort()
        ports.append(pty)
        tcp = TcpPort(args.tcp, host=args.bind) if args.tcp is not None else None
        if tcp:
            ports.append(tcp)
        for port in [pty.path] + ([tcp.url] if tcp else []):
            registry.register(port, None, kind="the board firmware under QEMU")
            registered.append(port)
        _write_port_file(args.port_file, pty.path)
        print(pty.path, flush=True)
        if not args.quiet:
            note(f"port {pty.path}" + (f", {tcp.url}" if tcp else "") + f"; {elf} under "
                 f"{qemu_board.QEMU} -M {qemu_board.MACHINE}" + (f" -icount shift={args.icount}" if args.icount is not None else "")
                 + f" (started in {__import__('time').monotonic() - t0:.2f} s); Ctrl-C stops", who="pdfs emulate")
        qemu_board.bridge(board, ports, should_stop)
    finally:
        for port in registered:
            _unregister_mine(registry, port)
        for p in ports:
            p.close()
        if board is not None:
            board.close()
            if not args.quiet:
                note(f"QEMU stopped; board sent {board.bytes_from_board} bytes, host {board.bytes_to_board}",
                     who="pdfs emulate")
    return 0


def run(args) -> int:
    if args.qemu:
        return run_qemu(args)
    if args.elf is not None or args.icount is not None or args.qemu_log is not None:
        raise PdfsError("--elf, --icount and --qemu-log need --qemu")
    from pdfs_host import emulator_registry as registry
    from pdfs_host.emulator.faults import FaultSpec
    from pdfs_host.emulator.pty_port import PtyPort, TcpPort
    from pdfs_host.emulator.runner import Emulator, EmulatorOptions, print_event
    from pdfs_host.emulator.tracker_out import TrackerOut, free_udp_port

    faults = FaultSpec.parse(args.faults)
    if args.flow:
        from pdfs_plant import FlowSpec, FlowSpecError
        try:
            FlowSpec.parse(args.flow)
        except (FlowSpecError, ValueError) as exc:
            raise PdfsError(f"bad --flow {args.flow!r}: {exc}", hint="see `pdfs emulate --help` (FLOW)") from None
    if args.plant is not None:
        from pdfs_host.emulator.plant_coupling import load_plant_overrides
        load_plant_overrides(args.plant)   # a bad file is one error line before anything starts
    if not 1 <= args.chunk_ms <= 5:
        raise PdfsError(f"--chunk-ms {args.chunk_ms}: must be 1..5")
    if not 0 < args.lookahead_ms <= 10_000:
        raise PdfsError(f"--lookahead-ms {args.lookahead_ms:g}: must be in (0, 10000]")
    if args.tcp is not None and not 0 <= args.tcp <= 65535:
        raise PdfsError(f"--tcp {args.tcp}: not a TCP port number")

    _clear_port_file(args.port_file)
    should_stop = _stop_on_signals()

    opts = EmulatorOptions(realtime=args.realtime, faults=faults, flow=args.flow, seed=args.seed,
                           flash_path=args.flash, volatile_flash=args.volatile_flash, baud=args.baud,
                           chunk_us=args.chunk_ms * 1000, lookahead_s=args.lookahead_ms / 1000.0,
                           status_path=args.status, tx_capture=args.tx_capture, plant=args.plant)
    say = (lambda text: None) if args.quiet else print_event
    emu = Emulator(opts, on_event=say)
    registered: list[str] = []
    try:
        pty = PtyPort()
        emu.attach_port(pty)
        tcp = None
        if args.tcp is not None:
            tcp = TcpPort(args.tcp, host=args.bind)
            emu.attach_port(tcp)
        tracker_url = args.tracker or f"udp://127.0.0.1:{free_udp_port()}"
        emu.attach_tracker(TrackerOut(emu.plant.tracker, tracker_url))
        for port in [pty.path] + ([tcp.url] if tcp else []):
            registry.register(port, tracker_url)
            registered.append(port)
        emu.status_info = {"port": pty.path, "tcp": tcp.url if tcp else None, "tracker": tracker_url}
        emu.write_status()
        _write_port_file(args.port_file, pty.path)
        print(pty.path, flush=True)
        say(f"port {pty.path}" + (f", {tcp.url}" if tcp else "") + f"; tracker {tracker_url}; "
            f"{emu.baud} baud; flash {emu.flash_path or '(volatile)'}; "
            f"{'real time' if args.realtime else 'fast'}; faults: {faults.describe()}"
            + (f"; status {args.status}" if args.status else "") + "; Ctrl-C stops")
        emu.run(should_stop, status_cb=emu.write_status)
    finally:
        for port in registered:
            _unregister_mine(registry, port)
        try:
            emu.write_status()
        finally:
            emu.close()
        if not args.quiet:
            st = emu.status()
            print_event(f"stopped at virtual {st['virtual_s']:.3f} s after {st['wall_s']:.1f} s "
                        f"(x{st['x_realtime'] or 0:.1f}); trials {st['trial']['started']}; "
                        f"board sent {st['link']['board_tx_bytes']} bytes, host {st['link']['host_rx_bytes']}")
        note(f"faults injected: {emu.counts.summary()}", who="pdfs emulate")
    return 0


def _unregister_mine(registry, port: str) -> None:
    """Removes the registry entry of `port` only if this process wrote it: a pty number is
    reused at once, and a newer emulator may already have registered the same path."""
    entry = registry.lookup(port)
    if entry is not None and entry.get("pid") == os.getpid():
        registry.unregister(port)
