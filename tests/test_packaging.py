"""The wheel's layout, read from pyproject.toml against the folders: one top-level package,
``burden``, and every folder of ``model/`` and ``service/`` in it with its data files."""

from __future__ import annotations

import fnmatch
import tomllib
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SETUPTOOLS = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]
FOLDERS = {"burden.model": ROOT / "model", "burden.service": ROOT / "service"}


def shipped_folders():
    for package, folder in FOLDERS.items():
        for path in [folder, *sorted(p for p in folder.rglob("*") if p.is_dir() and p.name != "__pycache__")]:
            yield ".".join([package, *path.relative_to(folder).parts]), path


def test_the_only_top_level_package_is_burden():
    assert SETUPTOOLS["package-dir"] == {"burden.model": "model", "burden.service": "service"}
    assert all(p.startswith("burden.") for p in SETUPTOOLS["packages"])


def test_every_folder_is_a_listed_package_with_its_data():
    data = SETUPTOOLS["package-data"]
    for package, path in shipped_folders():
        assert package in SETUPTOOLS["packages"], package
        for file in path.iterdir():
            if file.is_file() and file.suffix != ".py":
                assert any(fnmatch.fnmatch(file.name, pattern) for pattern in data.get(package, [])), file
