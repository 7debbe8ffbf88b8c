"""The Hydra tree composes in every combination we ship, and mvgnn-train runs each model."""

from __future__ import annotations

from pathlib import Path

import lightning as L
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


# Every app x every option of every group composes: tests/test_configs.py.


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


@pytest.mark.parametrize("model", MODELS)
def test_a_fast_dev_run_checkpoint_loads_with_nothing_passed(model, tmp_path):
    import torch

    cfg = _compose([f"model={model}", *TINY_DATA])
    module = instantiate(cfg.model)
    trainer = L.Trainer(fast_dev_run=True, logger=False, enable_progress_bar=False,
                        enable_model_summary=False, default_root_dir=str(tmp_path))  # fmt: skip
    trainer.fit(module, datamodule=instantiate(cfg.data))
    trainer.save_checkpoint(tmp_path / "run.ckpt")
    hparams = torch.load(tmp_path / "run.ckpt", weights_only=True)["hyper_parameters"]
    assert hparams["net"] == dict(cfg.model.net)  # the net config, as plain values
    again = type(module).load_from_checkpoint(tmp_path / "run.ckpt", weights_only=True)
    assert type(again.net) is type(module.net) and again.hparams.net == hparams["net"]
    for key, value in module.state_dict().items():
        assert torch.equal(value, again.state_dict()[key]), key


def test_the_checkpoint_and_the_logger_record_the_command_line_values(tmp_path):
    import torch
    import yaml

    overrides = ["model=mmg", "model.optimizer.lr=0.003", "model.net.hidden_channels=16",
                 *TINY_DATA, "trainer.max_epochs=1", "trainer.enable_progress_bar=false",
                 "trainer.log_every_n_steps=1", f"paths.output_dir={tmp_path}"]  # fmt: skip
    cfg = _compose(overrides)
    train(cfg)
    (path,) = (tmp_path / "checkpoints").glob("epoch_*.ckpt")
    checkpoint = torch.load(path, weights_only=True)  # plain values only
    # The module's own hyperparameters (what load_from_checkpoint passes back) leave out
    # the optimizer, a partial constructor: the run's record has it.
    assert checkpoint["hyper_parameters"]["net"]["hidden_channels"] == 16
    assert "optimizer" not in checkpoint["hyper_parameters"]
    run = checkpoint["run"]
    assert run["overrides"] == overrides
    assert run["config"]["model"]["optimizer"]["lr"] == 0.003
    assert run["config"]["data"]["train_size"] == 4 and run["config"]["seed"] == 0
    assert run["config"]["trainer"]["default_root_dir"] == str(tmp_path)  # resolved
    assert "hydra" not in run["config"]
    logged = yaml.safe_load((tmp_path / "csv" / "version_0" / "hparams.yaml").read_text())
    assert logged["net"]["hidden_channels"] == 16
    assert logged["config"]["model"]["optimizer"]["lr"] == 0.003
    assert logged["overrides"] == overrides and logged["config"]["data"]["val_size"] == 2
    again = hydra_class(cfg.model._target_).load_from_checkpoint(path)
    assert again.hparams.net["hidden_channels"] == 16


def test_a_training_sweep_names_its_folders_by_the_overrides_and_records_them(
    monkeypatch, tmp_path
):
    import sys

    import torch

    from mvgnn.train import main

    GlobalHydra.instance().clear()
    monkeypatch.setattr(sys, "argv", [
        "mvgnn-train", "-m", "model.net.hidden_channels=8,16", *TINY_DATA, "trainer.max_epochs=1",
        "+trainer.limit_train_batches=1", "+trainer.limit_val_batches=1", "logger=none",
        "trainer.enable_progress_bar=false", "seed=3", f"hydra.sweep.dir={tmp_path}",
    ])  # fmt: skip
    try:
        main()
    finally:
        GlobalHydra.instance().clear()
    common = ("+trainer.limit_train_batches=1,+trainer.limit_val_batches=1,data.batch_size=2,"
              "data.test_size=2,data.train_size=4,data.val_size=2,logger=none,{},seed=3,"
              "trainer.enable_progress_bar=False,trainer.max_epochs=1")  # fmt: skip
    jobs = [f"0_{common.format('model.net.hidden_channels=8')}",
            f"1_{common.format('model.net.hidden_channels=16')}"]  # fmt: skip
    assert sorted(p.name for p in tmp_path.iterdir() if p.is_dir()) == jobs
    for job, width in zip(jobs, (8, 16)):
        (path,) = (tmp_path / job / "checkpoints").glob("epoch_*.ckpt")
        checkpoint = torch.load(path, weights_only=True)
        assert checkpoint["hyper_parameters"]["net"]["hidden_channels"] == width
        assert f"model.net.hidden_channels={width}" in checkpoint["run"]["overrides"]
        assert checkpoint["run"]["config"]["paths"]["output_dir"] == str(tmp_path / job)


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


# A run long enough to be killed inside its second epoch: 24 steps of the CRG per epoch.
_RESUME = ["model=crg", "logger=none", "data.train_size=48", "data.val_size=4",
           "data.batch_size=2", "trainer.max_epochs=3", "trainer.enable_progress_bar=false",
           "curves=false"]  # fmt: skip


def _resumable(out: Path, *overrides: str):
    cfg = _compose([*_RESUME, *overrides])
    with open_dict(cfg):
        cfg.paths.output_dir = str(out)
        cfg.trainer.default_root_dir = str(out)
        if cfg.callbacks:
            cfg.callbacks.model_checkpoint.dirpath = str(out / "checkpoints")
    return cfg


def test_resumed_run_ends_with_the_metrics_of_an_uninterrupted_one(tmp_path):
    # The synthetic scenes and the CRG's training queries change with the epoch: a resumed
    # run must continue where the checkpoint left them.
    full = train(_resumable(tmp_path / "full", "data.train_size=8"))
    train(_resumable(tmp_path / "part", "data.train_size=8", "trainer.max_epochs=1"))
    last = tmp_path / "part" / "checkpoints" / "last.ckpt"
    resumed = train(_resumable(tmp_path / "part", "data.train_size=8", f"ckpt_path={last}"))
    assert resumed == full  # bit for bit, every metric
    without_states = _resumable(tmp_path / "plain", "data.train_size=8", "trainer.max_epochs=1")
    with open_dict(without_states):
        del without_states.callbacks["random_state"]
    train(without_states)
    last = tmp_path / "plain" / "checkpoints" / "last.ckpt"
    without_states.ckpt_path = str(last)
    without_states.trainer.max_epochs = 3
    # The training draws are dataset transforms seeded per (seed, epoch, index), not the
    # global generators: even without the random-state callback a resume ends the same.
    assert train(without_states)["train/loss"] == full["train/loss"]


def test_random_states_travel_in_a_weights_only_checkpoint(tmp_path):
    import random

    import numpy as np
    import torch

    from mvgnn.callbacks import RandomStateCheckpoint

    # numpy's legacy global generator on purpose: the one the callback saves.
    callback = RandomStateCheckpoint()
    torch.manual_seed(3), np.random.seed(3), random.seed(3)  # noqa: NPY002
    torch.save({"callbacks": {"RandomStateCheckpoint": callback.state_dict()}}, tmp_path / "c")
    expected = (torch.rand(4), np.random.rand(4), random.random())  # noqa: NPY002
    torch.manual_seed(0), np.random.seed(0), random.seed(0)  # noqa: NPY002
    saved = torch.load(tmp_path / "c", weights_only=True)["callbacks"]["RandomStateCheckpoint"]
    callback.load_state_dict(saved)
    assert torch.equal(torch.rand(4), expected[0])
    assert np.array_equal(np.random.rand(4), expected[1])  # noqa: NPY002
    assert random.random() == expected[2]
    with pytest.raises(ValueError, match=r"lacks \['numpy', 'python'\]"):
        callback.load_state_dict({"torch": saved["torch"]})


@pytest.mark.slow
def test_killed_run_resumes_from_its_last_checkpoint_to_the_same_metrics(tmp_path):
    import pickle
    import signal
    import subprocess
    import sys
    import time

    import torch

    killed = tmp_path / "killed"
    last = killed / "checkpoints" / "last.ckpt"
    script = Path(sys.executable).parent / "mvgnn-train"
    process = subprocess.Popen(
        [str(script), *_RESUME, f"hydra.run.dir={killed}"],
        stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
    )  # fmt: skip
    try:
        deadline = time.monotonic() + 300
        # Killed as soon as the first epoch's checkpoint is whole (it loads), inside the
        # second epoch: a fixed wait after the file appears let the faster code of
        # 2026-12-18 finish that epoch first (an epoch takes about a second here).
        while process.poll() is None and time.monotonic() < deadline:
            try:
                torch.load(last, weights_only=True)
                break
            except (FileNotFoundError, RuntimeError, EOFError, pickle.UnpicklingError):
                time.sleep(0.02)  # not there yet, or still being written
        assert process.poll() is None, "the run ended before it could be killed"
        process.send_signal(signal.SIGKILL)
        assert process.wait(timeout=60) == -signal.SIGKILL
    finally:
        if process.poll() is None:
            process.kill()
    # Killed after the first epoch's checkpoint and before the second's.
    assert torch.load(last, weights_only=True)["epoch"] == 0
    full = train(_resumable(tmp_path / "full"))
    # Into the killed run's own directory: ModelCheckpoint keeps its record of the best.
    resumed = train(_resumable(killed, f"ckpt_path={last}"))
    assert torch.load(last, weights_only=True)["epoch"] == 2
    assert resumed == full


def test_same_seed_gives_the_same_metrics_with_or_without_loader_workers(tmp_path):
    tiny = ["data.train_size=8", "trainer.max_epochs=2", "callbacks=none"]
    first = train(_resumable(tmp_path / "a", *tiny))
    # Worker processes do not change what is drawn: the scenes and their training graphs
    # (the module's transform, applied in the workers) are a function of (seed, epoch, index).
    assert train(_resumable(tmp_path / "b", *tiny, "data.num_workers=2")) == first
    assert train(_resumable(tmp_path / "c", *tiny, "seed=1"))["val/loss"] != first["val/loss"]


def test_last_checkpoint_is_the_latest_epoch_not_the_best(tmp_path):
    import torch

    # mode=max makes the first epoch the best (the loss falls): later epochs are not saved
    # as the best, and last.ckpt must still follow them (Lightning's save_last does not).
    cfg = _resumable(tmp_path, "data.train_size=8", "trainer.max_epochs=2",
                     "callbacks.model_checkpoint.mode=max")  # fmt: skip
    train(cfg)
    files = sorted(p.name for p in (tmp_path / "checkpoints").iterdir())
    assert files == ["epoch_000.ckpt", "last.ckpt"]
    assert torch.load(tmp_path / "checkpoints" / "last.ckpt", weights_only=True)["epoch"] == 1


class _RateLog(L.Callback):
    """The optimiser's rate at each training step."""

    def __init__(self):
        self.rates = []

    def on_train_batch_start(self, trainer, *args):
        self.rates.append(trainer.optimizers[0].param_groups[0]["lr"])


def _fit_rates(overrides: list[str], tmp_path, **trainer) -> list[float]:
    cfg = _compose(["model=mmg", "model.optimizer.lr=1e-3", *TINY_DATA, *overrides])
    rates = _RateLog()
    L.Trainer(
        accelerator="cpu", logger=False, enable_checkpointing=False, enable_progress_bar=False,
        enable_model_summary=False, limit_val_batches=0, callbacks=[rates],
        default_root_dir=str(tmp_path), **trainer,
    ).fit(instantiate(cfg.model), datamodule=instantiate(cfg.data))  # fmt: skip
    return rates.rates


def test_cosine_lr_schedule_decays_to_zero_over_the_run_a_step_at_a_time(tmp_path):
    import math

    # 4 scenes in batches of 2, 3 epochs: 6 optimiser steps.
    cosine = _fit_rates(["model.lr_schedule=cosine"], tmp_path, max_epochs=3)
    expected = [1e-3 * 0.5 * (1 + math.cos(math.pi * k / 6)) for k in range(6)]
    assert cosine == pytest.approx(expected, rel=1e-9)
    assert _fit_rates([], tmp_path, max_epochs=3) == [1e-3] * 6  # constant, the default
    assert _fit_rates(["model.lr_schedule=cosine"], tmp_path, max_steps=4) == pytest.approx(
        [1e-3 * 0.5 * (1 + math.cos(math.pi * k / 4)) for k in range(4)], rel=1e-9
    )


def test_lr_schedule_refuses_an_unknown_name_and_a_run_of_unknown_length(tmp_path):
    from mvgnn.models.crg import CRGModule

    with pytest.raises(ValueError, match=r"CRGModule: lr_schedule 'linear' is not one of"):
        CRGModule(lr_schedule="linear")
    with pytest.raises(ValueError, match=r"lr_schedule 'cosine' needs a run of known length"):
        _fit_rates(["model.lr_schedule=cosine"], tmp_path, max_epochs=-1, max_steps=-1)


def _tiny_stages(tmp_path, jobs: int, stage_overrides=None):
    from mvgnn.train import train_stages

    tiny = [*TINY_DATA, "trainer.max_epochs=1", "logger=none", "trainer.enable_progress_bar=false",
            "trainer.enable_model_summary=false"]  # fmt: skip
    GlobalHydra.instance().clear()
    with initialize_config_module(config_module="mvgnn.conf", version_base="1.3"):
        return train_stages(["mmg", "crg"], tiny, str(tmp_path), stage_overrides, jobs=jobs)


def test_stages_trained_two_at_once_equal_those_trained_in_turn(tmp_path):
    import torch

    in_turn, _ = _tiny_stages(tmp_path / "in_turn", jobs=1)
    at_once, metrics = _tiny_stages(tmp_path / "at_once", jobs=2)
    assert set(at_once) == {"mmg", "crg"} and "crg/train/loss" in metrics
    for stage in ("mmg", "crg"):
        assert at_once[stage].startswith(str(tmp_path / "at_once" / stage / "checkpoints"))
        assert "best checkpoint" in (tmp_path / "at_once" / stage / "console.log").read_text()
        a = torch.load(in_turn[stage], weights_only=False)["state_dict"]
        b = torch.load(at_once[stage], weights_only=False)["state_dict"]
        assert a.keys() == b.keys() and all(torch.equal(a[k], b[k]) for k in a)


def test_a_failing_stage_in_a_worker_names_itself_and_its_console_log(tmp_path):
    with pytest.raises(RuntimeError, match=r"(?s)stage crg failed .*lr_schedule 'linear'.*crg/co"):
        _tiny_stages(tmp_path, jobs=2, stage_overrides={"crg": ["model.lr_schedule=linear"]})
    assert "lr_schedule 'linear'" in (tmp_path / "crg" / "console.log").read_text()
    with pytest.raises(ValueError, match=r"stage_jobs: 0; expected >= 1"):
        _tiny_stages(tmp_path, jobs=0)


# What each training preset's stages make: the shipped checkpoint of the same network.
PRESET_CHECKPOINTS = {
    "shipped_modules": {"mmg": "mmg", "crg": "crg", "prg": "prg"},
    "realtime_modules": {"mmg": "mmg_long", "crg_fused_seeds": "crg_fused_seeds", "prg": "prg"},
}


@pytest.mark.parametrize("preset", sorted(PRESET_CHECKPOINTS))
def test_training_presets_reproduce_the_shipped_modules_settings_and_schedules(preset, tmp_path):
    import torch

    from mvgnn.assets import checkpoint_path
    from mvgnn.train import compose_stages

    GlobalHydra.instance().clear()
    with initialize_config_module(config_module="mvgnn.conf", version_base="1.3"):
        plan = compose("train", [f"experiment={preset}"])
        assert dict(PRESET_CHECKPOINTS[preset]).keys() == set(plan.stages)
        configs = compose_stages(
            list(plan.stages), [f"experiment={preset}"], str(tmp_path),
            {k: list(v) for k, v in plan.stage_overrides.items()},
        )  # fmt: skip
    for stage, name in PRESET_CHECKPOINTS[preset].items():
        cfg, shipped = configs[stage], torch.load(checkpoint_path(name), weights_only=False)
        settings = dict(instantiate(cfg.model).hparams)
        # Checkpoints made before lr_schedule existed trained at a constant rate. MMG's
        # clustering threshold is not trained: the chains choose it (threshold=auto).
        recorded = {"lr_schedule": "constant", **shipped["hyper_parameters"]}
        recorded.pop("threshold", None)
        # Every setting the checkpoint records (older ones predate some keys, and search
        # keys added since) is the preset's.
        for key, value in recorded.items():
            if isinstance(value, dict):
                assert {k: settings[key][k] for k in value} == value, (name, key)
            else:
                assert settings[key] == value, (name, key)
        steps = cfg.data.train_size // cfg.data.batch_size
        assert shipped["epoch"] + 1 == cfg.trainer.max_epochs, name
        assert shipped["global_step"] == cfg.trainer.max_epochs * steps, name
