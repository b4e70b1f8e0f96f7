"""Notes and warnings for the user, on stderr: the one place pdfs writes them.

Data goes to stdout; progress, diagnostics and warnings go here, each as one flushed line
prefixed with who says it (``pdfs: ...``, ``pdfs demo: ...``, ``pdfs emulate: ...``), so
that they interleave in order with a child process's output and never mix with the data.
Errors are `PdfsError`s, rendered once by the CLI (`pdfs_host.cli`).
"""

from __future__ import annotations

import sys

PROG = "pdfs"


def note(text: str, who: str | None = PROG) -> None:
    """One line on stderr, ``who: text`` (``text`` alone when ``who`` is None), flushed."""
    print(f"{who}: {text}" if who else text, file=sys.stderr, flush=True)


def warn(text: str, who: str = PROG) -> None:
    """``pdfs: warning: text`` on stderr: something the user should know, not a failure."""
    note(f"warning: {text}", who)
