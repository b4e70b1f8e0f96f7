"""`PdfsError`, the one error type of the pdfs tools, is defined in `pdfs_core.errors` (the
package every part shares); this is its name on the host side, where it is rendered once, at
the edge (`pdfs_host.cli.main`)."""

from pdfs_core.errors import PdfsError  # noqa: F401

__all__ = ["PdfsError"]
