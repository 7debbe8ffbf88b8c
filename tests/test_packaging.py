"""The package list in pyproject.toml is explicit (conf/ maps to mvgnn.conf): keep it whole."""

from __future__ import annotations

import tomllib
from pathlib import Path

from setuptools import find_packages

ROOT = Path(__file__).resolve().parent.parent


def test_pyproject_lists_every_package_and_maps_conf():
    config = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]
    on_disk = {p for p in find_packages(str(ROOT), include=["mvgnn*"])}
    on_disk |= {"mvgnn.conf"} | {"mvgnn.conf." + p for p in find_packages(str(ROOT / "conf"))}
    assert set(config["packages"]) == on_disk
    assert config["package-dir"] == {"mvgnn.conf": "conf"}
