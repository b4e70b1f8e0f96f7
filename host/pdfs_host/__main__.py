"""`python -m pdfs_host ...` is the same as `pdfs ...`."""

import sys

from pdfs_host.cli import main

sys.exit(main())
