"""The Hydra tree composes in every combination we ship, and mvgnn-train runs each model."""

from __future__ import annotations

from pathlib import Path

import pytest
from hydra import compose, initialize_config_module
from hydra.core.global_hydra import GlobalHydra
from hydra.utils import instantiate
from omegaconf import open_dict

from mvgnn.train import train


def hydra_class(target: str):
    from hydra.utils import get_class

    return get_class(target)


CONF = Path(__file__).resolve().parent.parent / "conf"
MODELS = sorted(p.stem for p in (CONF / "model").glob("*.yaml"))
SYNTHETIC_DATA = ["synthetic_shelf", "synthetic_campus"]
TINY_DATA = [
    "data.train_size=4", "data.val_size=2", "data.test_size=2", "data.batch_size=2",
]  # fmt: skip


def _compose(overrides: list[str]):
    GlobalHydra.instance().clear()
    with initialize_config_module(config_module="mvgnn.conf", version_base="1.3"):
        return compose(config_name="train", overrides=overrides, return_hydra_config=True)


@pytest.mark.parametrize("group", ["data", "model", "trainer", "callbacks", "logger"])
def test_every_config_of_every_group_composes(group):
    names = sorted(p.stem for p in (CONF / group).glob("*.yaml"))
    assert names
    for name in names:
        overrides = [f"{group}={name}"]
        if group == "data" and name == "synthetic":
            overrides.append("data.rig=campus")
        cfg = _compose(overrides)
        assert cfg[group] is not None or name == "none"


@pytest.mark.parametrize("model", MODELS)
def test_every_model_config_instantiates(model):
    cfg = _compose([f"model={model}"])
    module = instantiate(cfg.model)
    assert module.hparams  # built from plain values


@pytest.mark.parametrize("model", MODELS)
def test_train_fast_dev_run_for_every_model(model, tmp_path):
    cfg = _compose([f"model={model}", "logger=none", "callbacks=none", *TINY_DATA])
    with open_dict(cfg):
        cfg.trainer.fast_dev_run = True
        cfg.trainer.enable_progress_bar = False
        cfg.trainer.default_root_dir = str(tmp_path)
        cfg.paths.output_dir = str(tmp_path)
    metrics = train(cfg)
    assert "train/loss" in metrics


@pytest.mark.parametrize("data", SYNTHETIC_DATA)
def test_one_epoch_with_checkpoint_on_each_synthetic_rig(data, tmp_path):
    cfg = _compose([f"data={data}", "model=mmg", "logger=csv", *TINY_DATA])
    with open_dict(cfg):
        cfg.trainer.max_epochs = 1
        cfg.trainer.log_every_n_steps = 1
        cfg.trainer.enable_progress_bar = False
        cfg.paths.output_dir = str(tmp_path)
        cfg.trainer.default_root_dir = str(tmp_path)
        cfg.callbacks.model_checkpoint.dirpath = str(tmp_path / "checkpoints")
        cfg.logger.csv.save_dir = str(tmp_path)
    metrics = train(cfg)
    assert "val/loss" in metrics
    checkpoint = tmp_path / "checkpoints" / "last.ckpt"
    # Reloads with torch's safe (weights-only) loader: only plain values in the hyperparameters.
    module = hydra_class(cfg.model._target_).load_from_checkpoint(checkpoint)
    assert module.hparams == instantiate(cfg.model).hparams


def test_tensorboard_and_csv_loggers_write_curves(tmp_path):
    pytest.importorskip("tensorboardX")
    cfg = _compose(["model=crg", "logger=tensorboard", "callbacks=none", *TINY_DATA])
    with open_dict(cfg):
        cfg.trainer.max_epochs = 2
        cfg.trainer.log_every_n_steps = 1
        cfg.trainer.enable_progress_bar = False
        cfg.trainer.default_root_dir = str(tmp_path)
        cfg.paths.output_dir = str(tmp_path)
    train(cfg)
    events = list((tmp_path / "tensorboard").rglob("events.out.tfevents.*"))
    assert events and events[0].stat().st_size > 0
    header = (tmp_path / "csv" / "version_0" / "metrics.csv").read_text().splitlines()[0]
    assert "train/loss" in header and "val/loss" in header
    png = tmp_path / "training_curves.png"
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def _train_process(tmp_path, name: str, *overrides: str) -> Path:
    """Runs the installed mvgnn-train in a process of its own (DDP starts its ranks)."""
    import subprocess
    import sys

    out = tmp_path / name
    script = Path(sys.executable).parent / "mvgnn-train"
    common = ["model=crg", "data.train_size=16", "data.val_size=8", "trainer.max_epochs=2",
              "trainer.log_every_n_steps=1", "trainer.enable_progress_bar=false",
              f"hydra.run.dir={out}"]  # fmt: skip
    subprocess.run([str(script), *common, *overrides], check=True, capture_output=True,
                   timeout=600)  # fmt: skip
    return out


def _last_val_loss(run: Path) -> float:
    import csv

    with open(run / "csv" / "version_0" / "metrics.csv", newline="") as f:
        return [float(r["val/loss"]) for r in csv.DictReader(f) if r["val/loss"]][-1]


@pytest.mark.slow
def test_ddp_on_cpu_matches_one_process_and_writes_checkpoints_once(tmp_path):
    # Two gloo ranks of batch 2 see the scenes one process sees in batches of 4 (the frames
    # are sharded by blocks of the batch size), and validation is reduced across the ranks.
    ddp = _train_process(tmp_path, "ddp", "trainer=ddp", "data.batch_size=2")
    one = _train_process(tmp_path, "one", "trainer=cpu", "data.batch_size=4")
    assert (ddp / "train_ddp_process_1.log").exists()  # the second rank ran
    assert _last_val_loss(ddp) == pytest.approx(_last_val_loss(one), rel=1e-3)
    for run in (ddp, one):
        assert sorted(p.name for p in (run / "checkpoints").iterdir()) == [
            "epoch_001.ckpt", "last.ckpt",
        ]  # fmt: skip
