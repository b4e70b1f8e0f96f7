"""pdfs_train: dataset -> partitioned surrogate -> PPO -> policy artifacts, on the reference
plant (`pdfs_plant`) and the shared specs (`pdfs_core`).

Nothing heavy is imported here: `import pdfs_train` works without torch. Modules that need
torch import it themselves; torch comes with the `train` extra (`pip install -e '.[train]'`).
The host never imports this package, except `pdfs train` and `pdfs export`, inside their
functions (tests/test_import_direction.py).
"""

__all__: list[str] = []
