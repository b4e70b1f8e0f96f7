"""`pdfs`: the command line of the PD-FS toolchain.

Subcommands are the modules of `pdfs_host.commands` (see its docstring for how to add
one). Errors the user can act on are `PdfsError`s, rendered here once as one line on
stderr; usage errors look the same and exit 2; Ctrl-C exits 130.
"""

from __future__ import annotations

import argparse
import importlib
import os
import pkgutil
import re
import sys
from types import ModuleType
from typing import Iterable, Sequence

from pdfs_host import __version__
from pdfs_host.errors import PdfsError

PROG = "pdfs"
EXIT_USAGE = 2
EXIT_INTERRUPTED = 130

_INVALID_CHOICE_RE = re.compile(r"^argument (?P<arg>\S+): invalid choice: '(?P<value>[^']*)'")


class _Parser(argparse.ArgumentParser):
    """ArgumentParser whose usage errors become PdfsErrors (one line, exit 2)."""

    def error(self, message: str):  # type: ignore[override]
        match = _INVALID_CHOICE_RE.match(message)
        if match and match.group("arg") == "COMMAND":
            raise PdfsError(
                f"unknown command '{match.group('value')}'",
                hint=f"commands: {', '.join(_command_names(self))}; see `{PROG} --help`",
                exit_code=EXIT_USAGE,
            )
        raise PdfsError(message, hint=f"see `{self.prog} --help`", exit_code=EXIT_USAGE)


def _command_names(parser: argparse.ArgumentParser) -> list[str]:
    for action in parser._actions:  # noqa: SLF001 - argparse has no public accessor
        if isinstance(action, argparse._SubParsersAction):  # noqa: SLF001
            return sorted(action.choices)
    return []


class _UnavailableCommand:
    """Stands in for a command module that failed to import, so the rest still work."""

    def __init__(self, name: str, exc: BaseException):
        self.name = name
        self.exc = exc

    def register(self, subparsers) -> None:
        parser = subparsers.add_parser(self.name, help=f"(unavailable: {self.exc})", add_help=False)
        parser.add_argument("rest", nargs=argparse.REMAINDER)
        parser.set_defaults(func=self._fail)

    def _fail(self, args) -> int:
        missing = getattr(self.exc, "name", None)
        hint = "run `bash scripts/setup.sh`"
        if missing == "torch" or missing == "stable_baselines3":
            hint = "install the training extra: .venv/bin/pip install -e '.[train]'"
        raise PdfsError(f"command '{self.name}' is unavailable: {self.exc}", hint=hint)


def discover_commands() -> Iterable[ModuleType | _UnavailableCommand]:
    """Yields each command module of pdfs_host.commands, in name order."""
    from pdfs_host import commands

    for info in sorted(pkgutil.iter_modules(commands.__path__), key=lambda i: i.name):
        if info.name.startswith("_"):
            continue
        try:
            module = importlib.import_module(f"{commands.__name__}.{info.name}")
        except Exception as exc:  # noqa: BLE001 - one broken command must not break the CLI
            yield _UnavailableCommand(info.name, exc)
            continue
        if callable(getattr(module, "register", None)):
            yield module


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(
        prog=PROG,
        description="PD-FS robotic-fish toolchain: flash the board, run trials, emulate, compute metrics.",
    )
    parser.add_argument("--version", action="version", version=f"{PROG} {__version__}")
    subparsers = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    for module in discover_commands():
        module.register(subparsers)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Runs `pdfs` with argv (default: sys.argv[1:]); returns the exit status."""
    try:
        parser = build_parser()
        try:
            args = parser.parse_args(argv)
        except SystemExit as exc:  # --help / --version
            return exc.code if isinstance(exc.code, int) else (0 if exc.code is None else EXIT_USAGE)
        func = getattr(args, "func", None)
        if func is None:
            parser.print_help(sys.stderr)
            return EXIT_USAGE
        status = func(args)
        return 0 if status is None else int(status)
    except PdfsError as exc:
        print(exc.render(PROG), file=sys.stderr)
        return exc.exit_code
    except KeyboardInterrupt:
        print(f"{PROG}: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED
    except BrokenPipeError:
        # stdout closed early (e.g. `pdfs ... | head`): not an error of ours. Point stdout
        # at /dev/null so the interpreter's final flush does not raise again.
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        return 0


if __name__ == "__main__":
    sys.exit(main())
