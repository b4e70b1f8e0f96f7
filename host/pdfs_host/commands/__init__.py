"""Subcommands of `pdfs`, one module each; `pdfs_host.cli` loads a module when its command runs.

`COMMANDS` below is what `pdfs --help` and shell completion show without importing any
command module. To add a command `pdfs foo`:

1. create `pdfs_host/commands/foo.py` with a click command named `command`:

       import click
       from pdfs_host import cli_options as opt

       @opt.command("foo", help="What `pdfs foo --help` says.")
       @opt.port_option()                      # shared options: --port, --json, --seed
       @click.option("--bar", type=float, default=1.0, help="...")
       def command(**params) -> int:
           return run(opt.as_args(params))

       def run(args) -> int:                   # returns the exit status (None counts as 0)
           ...                                 # raise pdfs_host.errors.PdfsError for user-facing failures

2. add its one-line help to `COMMANDS`.

Import heavy or optional dependencies (torch, mujoco, the training package) inside `run`,
not at module level: `pdfs foo --help` imports the module. A module that fails to import
makes only its own command fail, with the reason. tests/test_cli_smoke.py checks that every
module here has a row in COMMANDS and the other way round.
"""

#: name -> the one-line help of `pdfs --help` (the command's module is not imported for it)
COMMANDS: dict[str, str] = {
    "demo": "end-to-end demo against the emulator: flash, trial, summary, plot",
    "doctor": "report what this machine has of the toolchain; exit 0 when the deploy set is complete",
    "emulate": "run the HIL emulator (firmware + simulated fish) behind a virtual serial port",
    "export": "export a checkpoint to policy.onnx, int8 model, blob, C header, vectors (all parity-checked)",
    "flash": "upload a policy blob over serial and/or build and upload the firmware",
    "info": "the board's identity and health: versions, build, target, policy, reset reason, clocks, faults",
    "metrics": "recompute a trial's summary (e_pos, COT, ...) from its log",
    "plant": "the reference plant: steady-gait sweep (speed, power, COT, St) and fit to trial logs",
    "plot": "plot a trial log to a PNG",
    "ports": "list serial ports (with VID:PID) and running emulators",
    "train": "run the PD-FS training pipeline (dataset, surrogate, PPO, export)",
    "trial": "run a timed trial on the board or emulator and log it",
}
