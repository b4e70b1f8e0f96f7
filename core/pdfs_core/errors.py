"""The one error type of the pdfs tools.

Code anywhere in pdfs (core, plant, host, training) raises `PdfsError(message, hint=...)`
for a problem the user can act on (bad input, missing tool, unreachable port). It is rendered
once, at the edge (`pdfs_host.cli.main`), as one line on stderr:

    pdfs: error: <message> (<hint>)

and the process exits with `exit_code`. Programming errors stay ordinary exceptions.
The exit statuses every command shares are here too: 1 (a PdfsError's default), 2 for a
usage error (bad or missing options, also click's own), 130 for Ctrl-C; a command may
add its own (`pdfs trial`: 3, the trial was aborted).
"""

from __future__ import annotations

EXIT_USAGE = 2
EXIT_INTERRUPTED = 130  # 128 + SIGINT, as a shell reports a process Ctrl-C stopped


class PdfsError(Exception):
    """A failure with a message for the user, an optional hint, and an exit code."""

    #: default exit status; subclasses or callers may choose another (never 0)
    exit_code: int = 1

    def __init__(self, message: str, hint: str | None = None, exit_code: int | None = None):
        super().__init__(message)
        self.message = message
        self.hint = hint
        if exit_code is not None:
            if exit_code == 0:
                raise ValueError("PdfsError.exit_code must be non-zero")
            self.exit_code = exit_code

    def render(self, prog: str = "pdfs") -> str:
        """The one-line form printed by the CLI."""
        text = f"{prog}: error: {self.message}"
        if self.hint:
            text += f" ({self.hint})"
        return text

    def __str__(self) -> str:
        return self.message if not self.hint else f"{self.message} ({self.hint})"
