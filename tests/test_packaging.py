"""The wheel's package list: every Python package and every folder of shipped data is a package
of its own, so the build prints no ``BuildBackendWarning: Package ... is absent``."""

from __future__ import annotations

import tomllib
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SETUPTOOLS = tomllib.loads((ROOT / "pyproject.toml").read_text(encoding="utf-8"))["tool"][
    "setuptools"
]


def _folder(package: str) -> Path:
    """The source folder of ``package`` under the ``package-dir`` mapping."""
    mapping = SETUPTOOLS.get("package-dir", {})
    parts = package.split(".")
    for i in range(len(parts), 0, -1):
        head = ".".join(parts[:i])
        if head in mapping:
            return ROOT / mapping[head] / Path(*parts[i:])
    return ROOT / Path(*parts)


def test_every_python_package_is_listed():
    found = {
        ".".join(p.parent.relative_to(ROOT).parts)
        for p in (ROOT / "mjtestbed").rglob("__init__.py")
    }
    assert found <= set(SETUPTOOLS["packages"]), sorted(found - set(SETUPTOOLS["packages"]))


def test_shipped_data_lies_in_listed_packages_of_its_own_folder():
    packages = set(SETUPTOOLS["packages"])
    for package, patterns in SETUPTOOLS["package-data"].items():
        assert package in packages, f"{package} has package-data but is not in packages"
        for pattern in patterns:
            # A pattern reaching into a subfolder ships data from a folder that is not a listed
            # package: setuptools warns once per such folder (and will stop shipping it).
            assert "/" not in pattern, f"{package}: {pattern!r} reaches into a subfolder"
        assert _folder(package).is_dir(), f"{package}: no folder {_folder(package)}"
