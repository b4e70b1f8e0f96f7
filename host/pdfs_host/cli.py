"""`pdfs`: the command line of the PD-FS toolchain, a click group.

The group knows each command's name and one-line help (`pdfs_host.commands.COMMANDS`) and
imports a command's module only when that command runs, completes or shows its --help
(click's lazy-group pattern), so `pdfs --help` and the deploy commands never import torch,
mujoco or the training package. Errors the user can act on are `PdfsError`s, rendered
here once as one line on stderr (`pdfs: error: <what> (<what to do>)`); click's own usage
errors are rendered the same way and exit 2; Ctrl-C exits 130; a closed stdout
(`pdfs ... | head`) is not an error.

    pdfs = "pdfs_host.cli:pdfs"      # the console script (pyproject.toml)
    main(argv) -> int                # the same, returning the status (python -m pdfs_host)
"""

from __future__ import annotations

import importlib
import os
import sys
from typing import Any, Sequence

import click

from pdfs_host import __version__
from pdfs_host.commands import COMMANDS
from pdfs_host.console import note
from pdfs_host.errors import EXIT_INTERRUPTED, EXIT_USAGE, PdfsError

PROG = "pdfs"


class _Interrupted(Exception):
    """Ctrl-C inside a command, carried past click (which would print a blank line first)."""


def _unavailable(name: str, exc: BaseException) -> click.Command:
    """Stands in for a command module that failed to import, so the rest still work."""

    def fail(rest: tuple[str, ...]) -> int:
        missing = getattr(exc, "name", None)
        hint = "run `bash scripts/setup.sh`"
        if missing in ("torch", "stable_baselines3"):
            hint = "install the training extra: .venv/bin/pip install -e '.[train]'"
        raise PdfsError(f"command '{name}' is unavailable: {exc}", hint=hint)

    return click.Command(name, callback=fail, short_help=f"(unavailable: {exc})", add_help_option=False,
                         params=[click.Argument(["rest"], nargs=-1, type=click.UNPROCESSED)],
                         context_settings={"ignore_unknown_options": True, "allow_extra_args": True})


class LazyGroup(click.Group):
    """A group whose commands are the modules of `pdfs_host.commands`, imported on first use.

    `lazy` maps a command name to (module, one-line help); a command added with
    `add_command` (eagerly) takes precedence over a lazy one of the same name."""

    def __init__(self, *args: Any, lazy: dict[str, tuple[str, str]], **kwargs: Any):
        super().__init__(*args, **kwargs)
        self.lazy = lazy

    def list_commands(self, ctx: click.Context) -> list[str]:
        return sorted(set(self.commands) | set(self.lazy))

    def get_command(self, ctx: click.Context, cmd_name: str) -> click.Command | None:
        if cmd_name in self.commands or cmd_name not in self.lazy:
            return self.commands.get(cmd_name)
        module_name, _ = self.lazy[cmd_name]
        try:
            module = importlib.import_module(module_name)
        except Exception as exc:  # noqa: BLE001 - one broken command must not break the CLI
            return _unavailable(cmd_name, exc)
        cmd = getattr(module, "command", None)
        if not isinstance(cmd, click.Command):
            raise TypeError(f"{module_name}.command is not a click command")
        return cmd

    def _short_help(self, ctx: click.Context, name: str, limit: int = 45) -> str:
        if name in self.commands:
            return self.commands[name].get_short_help_str(limit)
        return self.lazy[name][1]

    def format_commands(self, ctx: click.Context, formatter: click.HelpFormatter) -> None:
        """The command list from the table, without importing any command."""
        names = self.list_commands(ctx)
        if names:
            limit = formatter.width - 6 - max(len(n) for n in names)
            with formatter.section("Commands"):
                formatter.write_dl([(n, self._short_help(ctx, n, limit)) for n in names])

    def shell_complete(self, ctx: click.Context, incomplete: str):
        """Command names from the table (nothing imported), then the group's options."""
        from click.shell_completion import CompletionItem

        items = [CompletionItem(n, help=self._short_help(ctx, n)) for n in self.list_commands(ctx)
                 if n.startswith(incomplete)]
        return items + click.Command.shell_complete(self, ctx, incomplete)


class PdfsGroup(LazyGroup):
    """The `pdfs` group: its `main` renders every failure as one line and returns the status."""

    def make_context(self, info_name: str | None, args: list[str], parent: click.Context | None = None,
                     **extra: Any) -> click.Context:
        try:
            return super().make_context(info_name, args, parent, **extra)
        except BrokenPipeError:   # `pdfs --help | head`
            _stdout_to_devnull()
            raise click.exceptions.Exit(0) from None

    def invoke(self, ctx: click.Context) -> Any:
        try:
            return super().invoke(ctx)
        except KeyboardInterrupt:
            raise _Interrupted() from None
        except BrokenPipeError:   # `pdfs COMMAND ... | head`
            _stdout_to_devnull()
            return 0

    def main(self, args: Sequence[str] | None = None, prog_name: str | None = None,  # type: ignore[override]
             complete_var: str | None = None, standalone_mode: bool = True, **extra: Any) -> int:
        status = _status(lambda: super(PdfsGroup, self).main(args, prog_name or PROG, complete_var,
                                                             standalone_mode=False, **extra))
        if standalone_mode:
            sys.exit(status)
        return status


def _stdout_to_devnull() -> None:
    """stdout closed early (e.g. `pdfs ... | head`) is not an error of ours. Point stdout at
    /dev/null so the interpreter's final flush does not raise again."""
    devnull = os.open(os.devnull, os.O_WRONLY)
    os.dup2(devnull, sys.stdout.fileno())


def _status(run) -> int:
    """Runs click's main (not standalone) and turns its outcome into an exit status."""
    try:
        rv = run()
        return 0 if rv is None else int(rv)
    except PdfsError as exc:
        print(exc.render(PROG), file=sys.stderr)
        return exc.exit_code
    except click.exceptions.NoArgsIsHelpError as exc:
        print(exc.ctx.get_help(), file=sys.stderr)
        return EXIT_USAGE
    except click.UsageError as exc:
        print(usage_error(exc).render(PROG), file=sys.stderr)
        return EXIT_USAGE
    except click.ClickException as exc:
        print(PdfsError(_sentence(exc.format_message())).render(PROG), file=sys.stderr)
        return exc.exit_code
    except (_Interrupted, click.Abort, KeyboardInterrupt):
        note("interrupted")
        return EXIT_INTERRUPTED


def _sentence(text: str) -> str:
    """click's "Missing option '--port'." as this project writes it: "missing option '--port'"."""
    text = text.strip().rstrip(".")
    return text[:1].lower() + text[1:]


def _param_name(param: click.Parameter | None) -> str:
    if param is None:
        return ""
    if isinstance(param, click.Option):
        return max(param.opts, key=len)
    return param.human_readable_name


def usage_error(exc: click.UsageError) -> PdfsError:
    """A click usage error as the one-line PdfsError `pdfs` prints (exit 2)."""
    ctx = exc.ctx
    see = f"see `{ctx.command_path if ctx else PROG} --help`"
    if isinstance(exc, click.exceptions.NoSuchCommand) and ctx is not None:
        names = ", ".join(ctx.command.list_commands(ctx)) if isinstance(ctx.command, click.Group) else ""
        return PdfsError(f"unknown command '{exc.command_name}'", hint=f"commands: {names}; {see}",
                         exit_code=EXIT_USAGE)
    if isinstance(exc, click.NoSuchOption):
        close = f"did you mean {', '.join(exc.possibilities)}? " if exc.possibilities else ""
        return PdfsError(f"unrecognized arguments: {exc.option_name}", hint=close + see, exit_code=EXIT_USAGE)
    if isinstance(exc, click.exceptions.MissingParameter):
        what = exc.param_type or (exc.param.param_type_name if exc.param else "parameter")
        return PdfsError(f"missing {what} {_param_name(exc.param)}".rstrip(), hint=see, exit_code=EXIT_USAGE)
    if isinstance(exc, click.BadParameter) and exc.param is not None:
        return PdfsError(f"{_param_name(exc.param)} {_sentence(exc.message)}", hint=see, exit_code=EXIT_USAGE)
    return PdfsError(_sentence(exc.message), hint=see, exit_code=EXIT_USAGE)


@click.group(PROG, cls=PdfsGroup, lazy={name: (f"pdfs_host.commands.{name}", short) for name, short in COMMANDS.items()},
             subcommand_metavar="COMMAND [ARGS]...",
             context_settings={"help_option_names": ["-h", "--help"], "max_content_width": 100})
@click.version_option(__version__, "--version", prog_name=PROG, message="%(prog)s %(version)s")
def pdfs() -> None:
    """PD-FS robotic-fish toolchain: flash the board, run trials, emulate, compute metrics.

    `pdfs COMMAND --help` gives the options of a command. Shell completion (bash):
    eval "$(_PDFS_COMPLETE=bash_source pdfs)".
    """


def main(argv: Sequence[str] | None = None) -> int:
    """Runs `pdfs` with argv (default: sys.argv[1:]); returns the exit status."""
    return pdfs.main(argv, prog_name=PROG, standalone_mode=False)


if __name__ == "__main__":
    sys.exit(main())
