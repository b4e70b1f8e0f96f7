"""Shared pytest set-up for the pdfs tests.

* The packages are normally installed editable (scripts/setup.sh); if pytest runs from a
  Python where they are not, core/, plant/, host/ and training/ are put on sys.path so imports still work.
* `REPO_ROOT` / the `repo_root` fixture: the checkout's root, for tests that need files
  outside the packages (platformio.ini, firmware/, models/).
* `summary_line` fixture: a test hands it a line (a figure it measured, the CPU it ran on)
  and the line is printed in pytest's terminal summary, whether the test passed or not.
* Marker `slow` (registered in pyproject.toml): tests that take more than a few seconds.
  They run by default (scripts/test_all.sh runs everything); `pytest -m "not slow"`
  leaves them out while iterating.
"""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

import pytest

REPO_ROOT = Path(__file__).resolve().parent.parent

for _pkg, _parent in (("pdfs_core", REPO_ROOT / "core"), ("pdfs_plant", REPO_ROOT / "plant"),
                      ("pdfs_host", REPO_ROOT / "host"), ("pdfs_train", REPO_ROOT / "training")):
    if importlib.util.find_spec(_pkg) is None and str(_parent) not in sys.path:
        sys.path.insert(0, str(_parent))


@pytest.fixture(scope="session")
def repo_root() -> Path:
    return REPO_ROOT


def venv_bin(name: str) -> Path | None:
    """The console script `name` next to the running interpreter, if installed."""
    candidate = Path(sys.executable).parent / name
    return candidate if candidate.is_file() else None


_SUMMARY: list[str] = []


@pytest.fixture(scope="session")
def summary_line():
    """Call with a line to print in the terminal summary ("figures reported by the tests")."""
    def add(line: str) -> None:
        _SUMMARY.append(line)
        print(line)

    return add


def pytest_terminal_summary(terminalreporter):
    if _SUMMARY:
        terminalreporter.section("figures reported by the tests")
        for line in _SUMMARY:
            terminalreporter.write_line(line)
