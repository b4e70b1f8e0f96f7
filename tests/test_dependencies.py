"""What each install pulls (pyproject.toml, README "Install"): the base install, a deploy-only
host, pulls no torch and no MuJoCo; the `plant` extra brings MuJoCo without torch; the
`train` extra brings both.

The closure is resolved offline, from pyproject.toml and the metadata of the distributions
installed here (scripts/setup.sh installs every extra), each requirement's markers evaluated
for this Python and platform."""

from __future__ import annotations

import tomllib
from importlib import metadata
from pathlib import Path

import pytest
from packaging.requirements import Requirement
from packaging.utils import canonicalize_name

ROOT = Path(__file__).resolve().parent.parent
PROJECT = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]


def _project_requirements(extras: tuple[str, ...]) -> list[Requirement]:
    reqs = [Requirement(r) for r in PROJECT["dependencies"]]
    todo, seen = list(extras), set()
    while todo:
        extra = todo.pop()
        if extra in seen:
            continue
        seen.add(extra)
        for text in PROJECT["optional-dependencies"][extra]:
            req = Requirement(text)
            if canonicalize_name(req.name) == canonicalize_name(PROJECT["name"]):
                todo.extend(req.extras)
            else:
                reqs.append(req)
    return reqs


def closure(extras: tuple[str, ...] = ()) -> set[str]:
    """Canonical names of every distribution the install pulls, transitively."""
    out: set[str] = set()
    todo = [(r, ()) for r in _project_requirements(extras)]
    while todo:
        req, req_extras = todo.pop()
        if req.marker is not None and not any(req.marker.evaluate({"extra": e}) for e in (req_extras or ("",))):
            continue
        name = canonicalize_name(req.name)
        key = name + "[" + ",".join(sorted(req.extras)) + "]"
        if key in out:
            continue
        out.add(key)
        try:
            dist = metadata.distribution(req.name)
        except metadata.PackageNotFoundError:
            pytest.fail(f"{req.name} (required by pdfs{list(extras)}) is not installed: run `bash scripts/setup.sh`")
        for text in dist.requires or []:
            todo.append((Requirement(text), tuple(req.extras)))
    return {k.split("[")[0] for k in out}


def test_the_base_install_pulls_no_torch_and_no_mujoco():
    base = closure()
    assert {"numpy", "pyserial", "onnxruntime", "mcap", "matplotlib", "click"} <= base
    assert not base & {"torch", "mujoco", "gymnasium", "stable-baselines3", "scipy", "onnx"}, sorted(base)


def test_the_plant_extra_brings_mujoco_without_torch():
    plant = closure(("plant",))
    assert {"mujoco", "scipy"} <= plant
    assert "torch" not in plant


def test_the_train_extra_brings_torch_and_the_plant():
    train = closure(("train",))
    assert {"torch", "mujoco", "scipy", "gymnasium", "stable-baselines3", "onnx", "tensorboard"} <= train


def test_every_pin_is_exact():
    for text in PROJECT["dependencies"] + [r for v in PROJECT["optional-dependencies"].values() for r in v]:
        req = Requirement(text)
        if canonicalize_name(req.name) == "pdfs":
            continue
        assert str(req.specifier).startswith("=="), f"{text}: pin it with =="
