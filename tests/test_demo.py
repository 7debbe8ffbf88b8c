"""The README's main job runs and prints what it measured; train=true retrains first."""

from __future__ import annotations

import re

import pytest
from hydra import compose, initialize_config_module
from hydra.core.global_hydra import GlobalHydra
from omegaconf import open_dict

from mvgnn.demo import demo


@pytest.fixture(autouse=True)
def _cache(tmp_path, monkeypatch):
    """Chosen thresholds go to the test's own folder, never the user's cache."""
    monkeypatch.setenv("MVGNN_CACHE", str(tmp_path / "cache"))


def _run(overrides, tmp_path, capsys) -> str:
    GlobalHydra.instance().clear()
    # demo(train=true) composes the training configs: Hydra must stay initialised.
    with initialize_config_module(config_module="mvgnn.conf", version_base="1.3"):
        cfg = compose(config_name="demo", overrides=overrides)
        with open_dict(cfg):
            cfg.paths.output_dir = str(tmp_path)
        demo(cfg)
    return capsys.readouterr().out


def test_demo_synthetic_part_triangulates_back_and_robust_beats_dlt(capsys, tmp_path):
    out = _run([f"data_root={tmp_path}", "people=2", "outliers=0.2", "scenes=3"], tmp_path, capsys)
    chain = re.search(r"pose mAP ([\d.]+) \(before PRG ([\d.]+)\), MPJPE ([\d.]+) mm", out)
    assert chain is not None and 0.0 <= float(chain.group(1)) <= 100.0
    # The default chain (pipeline=realtime_seeded): MMG, CRG, triangulation and PRG.
    assert "Shipped MMG + CRG + triangulation + PRG on 3 synthetic" in out
    errors = {
        name: float(mm)
        for name, mm in re.findall(r"(weighted DLT|robust) .*?MPJPE\s+([\d.]+) mm", out)
    }
    assert set(errors) == {"weighted DLT", "robust"}
    assert errors["robust"] < 20.0 < errors["weighted DLT"]
    assert "Real Shelf data not found" in out
    pictures = sorted(p.name for p in (tmp_path / "pictures").glob("*.png"))
    assert pictures == ["synthetic_scene.png", "synthetic_views.png"]


def test_demo_real_part_reproduces_the_reference_pcp(capsys, data_dir, tmp_path):
    out = _run([f"data_root={data_dir}", "people=1", "scenes=2"], tmp_path, capsys)
    assert "average over actors 0, 1, 2: 96.3" in out
    # The default chain on the real detections (mvgnn-eval data=shelf: 97.9).
    assert "Shipped chain on the real Shelf detections (MMG + CRG + triangulation + PRG" in out
    assert "average over actors 0, 1, 2: 97.9" in out
    median = float(re.search(r"median ([\d.]+) px", out).group(1))
    assert 10.0 < median < 20.0
    assert (tmp_path / "pictures" / "shelf_views.png").stat().st_size > 10_000


@pytest.mark.slow
def test_demo_train_true_retrains_the_three_modules_and_uses_them(capsys, tmp_path):
    tiny = ["data.train_size=4", "data.val_size=2", "data.batch_size=2", "trainer.max_epochs=1",
            "logger=none", "trainer.enable_progress_bar=false", "stage_jobs=1"]  # fmt: skip
    overrides = [f"data_root={tmp_path}", "people=1", "scenes=2", "pictures=false", "train=true",
                 "train_overrides=[" + ",".join(f"'{o}'" for o in tiny) + "]"]  # fmt: skip
    out = _run(overrides, tmp_path, capsys)
    # The default chain's modules (experiment=realtime_modules), read back from the run's
    # checkpoints.yaml.
    assert re.search(r"Retrained mmg, crg_fused_seeds, prg in [\d.]+ min", out)
    assert "Retrained MMG + CRG + triangulation + PRG on 2 synthetic" in out
    for stage in ("mmg", "crg_fused_seeds", "prg"):
        assert (tmp_path / "train" / stage / "checkpoints" / "last.ckpt").exists()
    assert (tmp_path / "train" / "checkpoints.yaml").exists()


def test_demo_runs_the_pipeline_it_is_given(capsys, tmp_path):
    overrides = [f"data_root={tmp_path}", "people=1", "scenes=2", "pictures=false",
                 "pipeline=epi_tri", "prg_checkpoint=null"]  # fmt: skip
    out = _run(overrides, tmp_path, capsys)
    assert "Shipped Epi + triangulation on 2 synthetic" in out


def test_demo_trains_nothing_and_compiles_nothing_by_default():
    GlobalHydra.instance().clear()
    with initialize_config_module(config_module="mvgnn.conf", version_base="1.3"):
        cfg = compose(config_name="demo")
        compiled = compose(config_name="demo", overrides=["compile=true"])
    assert cfg.train is False and cfg.compile is False and compiled.compile is True
    assert cfg.train_experiment == "realtime_modules" and cfg.refiner_checkpoint.endswith("seeds")


def test_demo_bad_settings_are_named(tmp_path, capsys):
    with pytest.raises(ValueError, match="scenes, people"):
        _run(["scenes=0"], tmp_path, capsys)
