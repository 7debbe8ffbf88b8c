"""The package list in pyproject.toml is explicit (conf/ maps to mvgnn.conf): keep it whole."""

from __future__ import annotations

import tomllib
from pathlib import Path

import pytest
from setuptools import find_packages

ROOT = Path(__file__).resolve().parent.parent


def test_pyproject_lists_every_package_and_maps_conf():
    config = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]
    on_disk = {p for p in find_packages(str(ROOT), include=["mvgnn*"])}
    on_disk |= {"mvgnn.conf"} | {"mvgnn.conf." + p for p in find_packages(str(ROOT / "conf"))}
    assert set(config["packages"]) == on_disk
    assert config["package-dir"] == {"mvgnn.conf": "conf"}


def test_shipped_checkpoints_load_as_their_modules():
    from mvgnn.assets import SHIPPED_CHECKPOINTS, checkpoint_path
    from mvgnn.models.crg import CRGModule
    from mvgnn.models.mmg import MMGModule
    from mvgnn.models.prg import PRGModule

    classes = {"mmg": MMGModule, "crg": CRGModule, "prg": PRGModule}
    assert set(SHIPPED_CHECKPOINTS) == set(classes)
    for name, cls in classes.items():
        path = checkpoint_path(name)
        assert path.stat().st_size < 2_000_000  # small enough to ship
        module = cls.load_from_checkpoint(path)  # weights_only: plain hyperparameters
        assert isinstance(module, cls)
    assert MMGModule.load_from_checkpoint(checkpoint_path("mmg")).hparams.matcher == "learned"
    with pytest.raises(KeyError, match="no shipped checkpoint"):
        checkpoint_path("volumetric")
