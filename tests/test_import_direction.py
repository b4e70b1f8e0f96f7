"""The packages import one way (issue 14): core <- plant <- host, core <- plant <- training.

Every `import` and `from ... import` of every module (module top level and function bodies
alike, found with ast) is checked:

- pdfs_core imports none of the other three, and nothing outside the standard library but
  NumPy (and onnxruntime, inside the functions of artifacts/ort_check.py);
- pdfs_plant imports neither pdfs_host nor pdfs_train, and no torch;
- pdfs_host never imports pdfs_train, except inside the functions of the `pdfs train` and
  `pdfs export` commands (commands/train.py, commands/export.py), which load it lazily;
- pdfs_train never imports pdfs_host.

And at run time: importing every module of pdfs_core loads neither torch nor mujoco, and
importing every module of pdfs_plant loads no torch.
"""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
PACKAGES = {"pdfs_core": ROOT / "core", "pdfs_plant": ROOT / "plant", "pdfs_host": ROOT / "host",
            "pdfs_train": ROOT / "training"}
OURS = set(PACKAGES)
LAZY_TRAIN_IN_HOST = {"pdfs_host/commands/train.py", "pdfs_host/commands/export.py"}
CORE_THIRD_PARTY = {"numpy"}
CORE_LAZY_THIRD_PARTY = {"pdfs_core/artifacts/ort_check.py": {"onnxruntime"}}


def _modules(pkg: str) -> list[Path]:
    files = sorted((PACKAGES[pkg] / pkg).rglob("*.py"))
    assert files, f"no modules found for {pkg} under {PACKAGES[pkg]}"
    return files


def _imports(path: Path, pkg: str):
    """(top-level name, line, inside a function) for every import in the file; relative
    imports resolve to the file's own package."""
    tree = ast.parse(path.read_text(), filename=str(path))
    parents: dict[ast.AST, ast.AST] = {}
    for node in ast.walk(tree):
        for child in ast.iter_child_nodes(node):
            parents[child] = node

    def in_function(node: ast.AST) -> bool:
        while node in parents:
            node = parents[node]
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef, ast.Lambda)):
                return True
        return False

    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for alias in node.names:
                yield alias.name.split(".")[0], node.lineno, in_function(node)
        elif isinstance(node, ast.ImportFrom):
            name = pkg if node.level else (node.module or "").split(".")[0]
            yield name, node.lineno, in_function(node)


def _rel(path: Path, pkg: str) -> str:
    return path.relative_to(PACKAGES[pkg]).as_posix()


def _violations(pkg: str, rule) -> list[str]:
    bad = []
    for path in _modules(pkg):
        rel = _rel(path, pkg)
        for name, line, lazy in _imports(path, pkg):
            why = rule(rel, name, lazy)
            if why:
                bad.append(f"{rel}:{line}: imports {name} ({why})")
    return bad


def test_the_walk_sees_function_bodies_and_relative_imports(tmp_path):
    src = tmp_path / "m.py"
    src.write_text("import os\nfrom . import sibling\n\ndef f():\n    from pdfs_train import x\n")
    found = sorted(_imports(src, "pdfs_host"))
    assert found == [("os", 1, False), ("pdfs_host", 2, False), ("pdfs_train", 5, True)]


def test_core_imports_only_the_standard_library_and_numpy():
    stdlib = set(sys.stdlib_module_names)

    def rule(rel, name, lazy):
        if name == "pdfs_core" or name in stdlib or name == "__future__":
            return None
        if name in OURS:
            return "pdfs_core imports no other pdfs package"
        if name in CORE_THIRD_PARTY:
            return None
        if lazy and name in CORE_LAZY_THIRD_PARTY.get(rel, set()):
            return None
        return "pdfs_core is torch-free and mujoco-free: NumPy at most"

    assert _violations("pdfs_core", rule) == []


def test_plant_imports_neither_host_nor_training_nor_torch():
    def rule(rel, name, lazy):
        if name in ("pdfs_host", "pdfs_train"):
            return "the plant depends on pdfs_core only"
        if name == "torch":
            return "the plant is torch-free"
        return None

    assert _violations("pdfs_plant", rule) == []


def test_host_loads_training_only_inside_the_train_and_export_commands():
    def rule(rel, name, lazy):
        if name != "pdfs_train":
            return None
        if rel in LAZY_TRAIN_IN_HOST and lazy:
            return None
        return "pdfs_host never imports pdfs_train (`pdfs train` and `pdfs export` load it inside their functions)"

    assert _violations("pdfs_host", rule) == []


def test_training_never_imports_the_host():
    def rule(rel, name, lazy):
        return "pdfs_train never imports pdfs_host" if name == "pdfs_host" else None

    assert _violations("pdfs_train", rule) == []


def _dotted(pkg: str) -> list[str]:
    out = []
    for path in _modules(pkg):
        parts = list(path.relative_to(PACKAGES[pkg]).with_suffix("").parts)
        if parts[-1] == "__init__":
            parts.pop()
        if parts[-1] == "__main__":
            continue
        out.append(".".join(parts))
    return out


@pytest.mark.parametrize(("pkg", "banned"), [("pdfs_core", ("torch", "mujoco")), ("pdfs_plant", ("torch",))])
def test_importing_every_module_loads_no_banned_package(pkg, banned):
    code = ("import importlib, sys\n"
            f"for m in {_dotted(pkg)!r}:\n    importlib.import_module(m)\n"
            f"print(' '.join(sorted(b for b in {banned!r} if b in sys.modules)))\n")
    path = ":".join(str(p) for p in PACKAGES.values())
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120,
                         env={"PYTHONPATH": path, "PATH": "/usr/bin:/bin"})
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "", f"importing {pkg} loaded {out.stdout.strip()}"


def test_one_seeding_path():
    from pdfs_core import seeding as core_seeding
    from pdfs_train import seeding as train_seeding

    assert train_seeding.derive_seed is core_seeding.derive_seed
    assert train_seeding.np_rng is core_seeding.np_rng
