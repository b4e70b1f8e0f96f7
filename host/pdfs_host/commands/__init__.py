"""Subcommands of `pdfs`, one module each, discovered by `pdfs_host.cli`.

To add a command `pdfs foo`, create `pdfs_host/commands/foo.py` with

    def register(subparsers):
        p = subparsers.add_parser("foo", help="one line shown in `pdfs --help`")
        p.add_argument(...)
        p.set_defaults(func=run)

    def run(args) -> int:      # returns the exit status (None counts as 0)
        ...                    # raise pdfs_host.errors.PdfsError for user-facing failures

Nothing else needs to change. Import heavy or optional dependencies (torch, mujoco)
inside `run`, not at module level, so that `pdfs --help` stays fast and works without
them. Modules whose name starts with "_" are not commands.
"""
