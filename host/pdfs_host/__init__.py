"""pdfs_host: the `pdfs` command line (flash, trial, emulate, metrics, plot) and the HIL emulator.

Runs without torch. Entry point: `pdfs_host.cli:pdfs` (a click group; `python -m pdfs_host` is the same).
"""

__version__ = "0.1.0"
