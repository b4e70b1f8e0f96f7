"""`python -m pdfs_host.artifacts.ort_check MODEL BLOB -n N [--json]`: the former name of
`python -m pdfs_core.artifacts.ort_check` (see there), kept so that published commands work."""

import sys

from pdfs_core.artifacts.ort_check import *  # noqa: F401,F403
from pdfs_core.artifacts.ort_check import main

if __name__ == "__main__":
    sys.exit(main())
