"""`PdfsError`, the one error type of the pdfs tools, and the shared exit statuses are defined
in `pdfs_core.errors` (the package every part shares); this is their name on the host side,
where a PdfsError is rendered once, at the edge (`pdfs_host.cli`)."""

from pdfs_core.errors import EXIT_INTERRUPTED, EXIT_USAGE, PdfsError  # noqa: F401

__all__ = ["EXIT_INTERRUPTED", "EXIT_USAGE", "PdfsError"]
