#!/usr/bin/env python3
"""Provision PlatformIO's core package `tool-scons` without PlatformIO's registry.

PlatformIO runs every build through its core package `tool-scons` and downloads it from
its own registry, which these machines cannot reach. This script writes a stand-in
package that runs the SCons installed by pip (the `dev` extra pins the same SCons
release that PlatformIO asks for), in the place PlatformIO looks:
`$PLATFORMIO_CORE_DIR/packages/tool-scons/` (see platformio/package/manager/core.py).

Rules, so that a machine that does reach the registry is never broken:
  * if PlatformIO already finds a `tool-scons` that satisfies its requirement and it is
    not ours, nothing is touched;
  * a package is ours when it holds the marker file `.pdfs-offline` (written here);
    ours is rewritten only when its content would change;
  * a foreign folder in the way is never modified: ours goes beside it instead.

Run with the Python that runs PlatformIO (`.venv/bin/python scripts/pio_offline.py`).
Exit status 0 when PlatformIO can build afterwards; `--check` only reports.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path

MARKER = ".pdfs-offline"
PKG_NAME = "tool-scons"


class ProvisionError(Exception):
    pass


def _requirement() -> str:
    from platformio.dependencies import get_core_dependencies

    return get_core_dependencies()[PKG_NAME]


def _packages_dir() -> Path:
    # Same resolution as PlatformIO: PLATFORMIO_PACKAGES_DIR, else <core_dir>/packages,
    # core_dir from PLATFORMIO_CORE_DIR or ~/.platformio.
    from platformio.project.config import ProjectConfig

    return Path(ProjectConfig.get_instance().get("platformio", "packages_dir"))


def _version_from_requirement(req: str) -> str:
    version = req.lstrip("~^=<> ")
    parts = version.split(".")
    if len(parts) != 3 or not all(p.isdigit() for p in parts):
        raise ProvisionError(f"cannot read a version from the requirement {req!r}")
    return version


def _scons_release(pkg_version: str) -> str:
    """tool-scons 4.41101.0 wraps SCons 4.11.1 (minor = 4MMPP)."""
    major, minor, _ = (int(p) for p in pkg_version.split("."))
    return f"{major}.{(minor % 10000) // 100}.{minor % 100}"


def _find_installed(req: str):
    from platformio.package.manager.tool import ToolPackageManager
    from platformio.package.meta import PackageSpec

    pm = ToolPackageManager(str(_packages_dir()))
    return pm.get_package(PackageSpec(owner="platformio", name=PKG_NAME, requirements=req))


def _scons_import_dir() -> str:
    try:
        import SCons  # noqa: F401
        import SCons.Script  # noqa: F401
    except ImportError as exc:
        raise ProvisionError(
            "SCons is not importable by this Python; install the project with "
            "`pip install -e '.[dev]'` (it pins scons) and run this script with .venv/bin/python"
        ) from exc
    return str(Path(SCons.__file__).resolve().parent.parent)


def _expected_files(version: str, scons_dir: str) -> dict[str, str]:
    package_json = {
        "name": PKG_NAME,
        "version": version,
        "description": "SCons from pip, provisioned offline by the pdfs project (scripts/pio_offline.py)",
        "system": "*",
    }
    piopm = {
        "type": "tool",
        "name": PKG_NAME,
        "version": version,
        "spec": {"owner": "platformio", "id": None, "name": PKG_NAME, "requirements": None, "uri": None},
    }
    scons_py = f'''#!/usr/bin/env python3
# Written by the pdfs project (scripts/pio_offline.py): runs the SCons that pip installed,
# standing in for PlatformIO's registry package {PKG_NAME} {version}.
import sys

try:
    import SCons.Script
except ImportError:
    sys.path.insert(0, {scons_dir!r})
    import SCons.Script

if __name__ == "__main__":
    sys.exit(SCons.Script.main())
'''
    marker = json.dumps(
        {"written_by": "pdfs scripts/pio_offline.py", "scons_from": scons_dir}, indent=1
    )
    return {
        "package.json": json.dumps(package_json, indent=2) + "\n",
        ".piopm": json.dumps(piopm) + "\n",
        "scons.py": scons_py,
        MARKER: marker + "\n",
    }


def _is_ours(path: Path) -> bool:
    return (path / MARKER).is_file()


def _write_if_changed(pkg_dir: Path, files: dict[str, str]) -> list[str]:
    changed = []
    pkg_dir.mkdir(parents=True, exist_ok=True)
    for name, text in files.items():
        target = pkg_dir / name
        if target.is_file() and target.read_text(encoding="utf-8") == text:
            continue
        tmp = target.with_name(target.name + ".tmp")
        tmp.write_text(text, encoding="utf-8")
        os.replace(tmp, target)
        changed.append(name)
    return changed


def provision(check_only: bool = False, quiet: bool = False) -> int:
    def say(msg: str) -> None:
        if not quiet:
            print(f"pio_offline: {msg}")

    req = _requirement()
    version = _version_from_requirement(req)
    packages = _packages_dir()
    found = _find_installed(req)

    if found is not None and not _is_ours(Path(found.path)):
        say(f"{PKG_NAME} {found.metadata.version} already installed at {found.path} (not ours); left alone")
        return 0

    scons_dir = _scons_import_dir()
    import SCons

    want = _scons_release(version)
    have = getattr(SCons, "__version__", "?")
    if have != want:
        say(f"warning: PlatformIO asks for {PKG_NAME} {req} (SCons {want}); pip has SCons {have}")

    files = _expected_files(version, scons_dir)
    if found is not None:
        pkg_dir = Path(found.path)
    else:
        pkg_dir = packages / PKG_NAME
        if pkg_dir.exists() and not _is_ours(pkg_dir):
            # A foreign tool-scons of another version: keep it, install ours beside it.
            pkg_dir = packages / f"{PKG_NAME}@{version}"
            if pkg_dir.exists() and not _is_ours(pkg_dir):
                raise ProvisionError(f"{pkg_dir} exists and was not written by this script; remove it or fix it by hand")

    if check_only:
        missing = [n for n, t in files.items() if not (pkg_dir / n).is_file() or (pkg_dir / n).read_text(encoding="utf-8") != t]
        if missing:
            say(f"{PKG_NAME} at {pkg_dir} needs provisioning (differs: {', '.join(missing)})")
            return 1
        say(f"{PKG_NAME} {version} provisioned at {pkg_dir}")
        return 0

    changed = _write_if_changed(pkg_dir, files)
    if changed:
        say(f"wrote {PKG_NAME} {version} (SCons {have}) at {pkg_dir}: {', '.join(changed)}")
    else:
        say(f"{PKG_NAME} {version} already provisioned at {pkg_dir}")

    if _find_installed(req) is None:
        raise ProvisionError(f"PlatformIO does not see {pkg_dir} as {PKG_NAME} {req}")
    return 0


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--check", action="store_true", help="only report; exit 1 if provisioning is needed")
    parser.add_argument("-q", "--quiet", action="store_true")
    args = parser.parse_args(argv)
    try:
        return provision(check_only=args.check, quiet=args.quiet)
    except ImportError as exc:
        print(f"pio_offline: error: PlatformIO is not importable ({exc}); run with .venv/bin/python", file=sys.stderr)
        return 2
    except ProvisionError as exc:
        print(f"pio_offline: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
