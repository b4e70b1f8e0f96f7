"""pdfs_train: reference plant -> dataset -> partitioned surrogate -> PPO -> policy artifacts.

Nothing heavy is imported here: `import pdfs_train` works without torch (the host and the
tests import parts of it, e.g. the plant). Modules that need torch import it themselves;
torch comes with the `train` extra (`pip install -e '.[train]'`).
"""

__all__: list[str] = []
