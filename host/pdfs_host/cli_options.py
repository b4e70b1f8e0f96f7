"""The options several `pdfs` commands share, defined once, and the decorators of a command.

    from pdfs_host import cli_options as opt

    @opt.command("info", help="...")          # its one-line help is pdfs_host.commands.COMMANDS["info"]
    @opt.port_option()                         # --port PORT: a device path or a pyserial URL, checked
    @opt.json_option("the report")            # --json
    def command(**params) -> int:
        return run(opt.as_args(params))        # run(args) reads args.port, args.json

`--seed N` (`seed_option`) is a non-negative integer. Values are checked when the command
line is parsed, so a bad one is a usage error (exit 2) before anything is opened.
"""

from __future__ import annotations

import pkgutil
from pathlib import Path
from types import SimpleNamespace
from typing import Any, Callable

import click

from pdfs_host.commands import COMMANDS

PORT_HELP = ("the board's serial device (/dev/ttyACM0; `pdfs ports` lists them) or a pyserial URL "
             "(socket://HOST:PORT, rfc2217://HOST:PORT, loop://); `pdfs emulate` prints the emulator's port")

#: click's type for a file or folder argument given as a pathlib.Path (nothing checked: the
#: command says what is wrong with it, in its own words)
PATH = click.Path(path_type=Path)


class _OwnUsageErrors:
    """Usage errors the parser raises without a context (a missing option value) get the
    command's, so that their one line names the command's --help."""

    def parse_args(self, ctx: click.Context, args: list[str]) -> list[str]:
        try:
            return super().parse_args(ctx, args)  # type: ignore[misc]
        except click.UsageError as exc:
            if exc.ctx is None:
                exc.ctx, exc.cmd = ctx, ctx.command
            raise


class Command(_OwnUsageErrors, click.Command):
    """A `pdfs` command."""


class Group(_OwnUsageErrors, click.Group):
    """A `pdfs` command with subcommands (`pdfs plant sweep`)."""

    command_class = Command


def _short_help(name: str) -> str:
    try:
        return COMMANDS[name]
    except KeyError:
        raise LookupError(f"command {name!r} has no row in pdfs_host.commands.COMMANDS: add its one-line help "
                          "there") from None


def command(name: str, **kwargs: Any) -> Callable[[Callable], click.Command]:
    """`click.command(name)` with the one-line help of the commands table."""
    return click.command(name, cls=Command, short_help=_short_help(name), **kwargs)


def group(name: str, **kwargs: Any) -> Callable[[Callable], click.Group]:
    """`click.group(name)` with the one-line help of the commands table (commands with subcommands)."""
    return click.group(name, cls=Group, short_help=_short_help(name), **kwargs)


def as_args(params: dict[str, Any]) -> SimpleNamespace:
    """A command's parsed parameters as attributes (args.port, args.json, ...)."""
    return SimpleNamespace(**params)


def verbatim(text: str) -> str:
    """Help text printed as written (click rewraps every paragraph not marked with \\b)."""
    return "\n\n".join("\b\n" + para for para in text.strip("\n").split("\n\n"))


def pyserial_schemes() -> list[str]:
    """The URL schemes pyserial's serial_for_url opens (socket, rfc2217, loop, ...)."""
    import importlib

    import serial

    schemes = set()
    for package_name in serial.protocol_handler_packages:
        package = importlib.import_module(package_name)
        for info in pkgutil.iter_modules(package.__path__):
            if info.name.startswith("protocol_"):
                schemes.add(info.name[len("protocol_"):])
    return sorted(schemes)


def _check_port(ctx: click.Context, param: click.Parameter, value: str | None) -> str | None:
    if value is None:
        return None
    if not value.strip():
        raise click.BadParameter("is empty: give the board's serial device or a pyserial URL (socket://HOST:PORT)")
    if "://" in value:
        scheme = value.split("://", 1)[0]
        known = pyserial_schemes()
        if scheme not in known:
            raise click.BadParameter(f"{value}: pyserial opens no {scheme}:// URL (it knows "
                                     f"{', '.join(s + '://' for s in known)})")
    return value


def port_option(required: bool = True) -> Callable:
    """--port PORT: a serial device path or a pyserial URL (its scheme checked here; whether
    the port exists is said when it is opened, after the command's other checks)."""
    return click.option("--port", required=required, metavar="PORT", callback=_check_port, help=PORT_HELP)


def json_option(what: str = "the result") -> Callable:
    """--json: data as one JSON document on stdout (progress stays on stderr)."""
    return click.option("--json", is_flag=True, help=f"print {what} as one JSON document on stdout")


class _Seed(click.ParamType):
    name = "N"

    def convert(self, value: Any, param: click.Parameter | None, ctx: click.Context | None) -> int:
        if isinstance(value, int) and not isinstance(value, bool):
            seed = value
        else:
            try:
                seed = int(str(value), 10)
            except ValueError:
                self.fail(f"{value!r} is not an integer: a seed is an integer >= 0", param, ctx)
        if seed < 0:
            self.fail(f"{seed} is negative: a seed is an integer >= 0", param, ctx)
        return seed


SEED = _Seed()


def seed_option(help: str, default: int | None = 0) -> Callable:
    """--seed N: the seed of a command's randomness, an integer >= 0."""
    return click.option("--seed", type=SEED, default=default, metavar="N", help=help)
