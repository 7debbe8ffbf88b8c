"""The package list in pyproject.toml is explicit (conf/ maps to mvgnn.conf): keep it whole."""

from __future__ import annotations

import tomllib
from pathlib import Path

import pytest
import torch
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
    from mvgnn.models.volumetric import VolumetricPoseModule
    from mvgnn.models.volumetric_detector import VolumetricPersonDetector

    classes = {
        "mmg": MMGModule, "mmg_long": MMGModule, "crg": CRGModule, "crg_fused": CRGModule,
        "crg_fused_seeds": CRGModule,
        "prg": PRGModule, "mlp_baseline": CRGModule, "volumetric": VolumetricPoseModule,
        "prg_heatmap_fusion": PRGModule, "prg_volumetric": PRGModule,
        "volumetric_detector": VolumetricPersonDetector,
    }  # fmt: skip
    assert set(SHIPPED_CHECKPOINTS) == set(classes)
    total = 0
    for name, cls in classes.items():
        path = checkpoint_path(name)
        total += path.stat().st_size
        module = cls.load_from_checkpoint(path)  # weights_only: plain hyperparameters
        assert isinstance(module, cls)
        assert "optimizer_states" not in torch.load(path, weights_only=True)
    assert total < 6_500_000  # a few MB inside the package
    for name in ("mmg", "mmg_long"):
        assert MMGModule.load_from_checkpoint(checkpoint_path(name)).hparams.matcher == "learned"
    prg = PRGModule.load_from_checkpoint(checkpoint_path("prg_volumetric"))
    # The PRG of the volumetric estimator points at the shipped volumetric module, not a path
    # of the training machine.
    assert prg.hparams.initial_estimator == {"name": "volumetric", "checkpoint": "shipped"}
    with pytest.raises(KeyError, match="no shipped checkpoint"):
        checkpoint_path("voxelpose")


def test_console_scripts_point_at_hydra_apps():
    import importlib

    scripts = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["scripts"]
    apps = {"mvgnn-demo", "mvgnn-train", "mvgnn-eval", "mvgnn-infer", "mvgnn-bench"}
    assert set(scripts) == apps | {"mvgnn-collect-sweep"}  # that one reads a sweep's folders
    for name, target in scripts.items():
        module, function = target.split(":")
        assert callable(getattr(importlib.import_module(module), function))
        config = module.split(".")[-1].replace("evaluate", "eval")
        assert (ROOT / "conf" / f"{config}.yaml").exists() or name not in apps
