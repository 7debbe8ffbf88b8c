"""Each console script runs as the installed Hydra app (its ``main``, command-line overrides
and all) on a tiny config, in this process (a subprocess per script would cost the import
of Lightning each time)."""

from __future__ import annotations

import json
import sys

import pytest
import yaml
from hydra.core.global_hydra import GlobalHydra

from mvgnn.data.predictions import read_predictions
from mvgnn.io import read_poses
from mvgnn.paths import data_root

TINY_DATA = ["data.train_size=4", "data.val_size=2", "data.test_size=2", "data.batch_size=2"]


def _run(monkeypatch, main, *overrides):
    GlobalHydra.instance().clear()
    monkeypatch.setattr(sys, "argv", ["mvgnn", *overrides, "hydra.job.chdir=false"])
    main()
    GlobalHydra.instance().clear()


def test_mvgnn_train_one_module_and_all_three_in_sequence(monkeypatch, tmp_path):
    from mvgnn.train import main

    tiny = [*TINY_DATA, "trainer.max_epochs=1", "trainer.log_every_n_steps=1",
            "trainer.enable_progress_bar=false", "trainer.enable_model_summary=false"]  # fmt: skip
    _run(monkeypatch, main, "model=crg", *tiny, f"hydra.run.dir={tmp_path / 'one'}")
    assert (tmp_path / "one" / "checkpoints" / "last.ckpt").exists()
    assert (tmp_path / "one" / "csv" / "version_0" / "metrics.csv").exists()
    _run(monkeypatch, main, "stages=[mmg,crg,prg]", "logger=none", *tiny,
         f"hydra.run.dir={tmp_path / 'all'}")  # fmt: skip
    listed = yaml.safe_load((tmp_path / "all" / "checkpoints.yaml").read_text())
    assert set(listed) == {"mmg", "crg", "prg"}
    for stage, path in listed.items():
        assert path.startswith(str(tmp_path / "all" / stage / "checkpoints"))


def test_mvgnn_train_names_the_wrong_stage(monkeypatch, tmp_path):
    from hydra import compose, initialize_config_module

    from mvgnn.train import train

    GlobalHydra.instance().clear()
    with initialize_config_module(config_module="mvgnn.conf", version_base="1.3"):
        cfg = compose("train", ["stages=[mmg]", "stage_overrides={crg: ['trainer.max_epochs=1']}"])
        with pytest.raises(ValueError, match=r"stage_overrides: \['crg'\] are not in stages"):
            train(cfg, overrides=[])


def test_mvgnn_eval_prints_and_writes_metrics_and_predictions(monkeypatch, tmp_path):
    from mvgnn.evaluate import main

    _run(monkeypatch, main, "data=synthetic_shelf", "data.test_size=2", "pipeline=epi_tri",
         "progress=false", f"hydra.run.dir={tmp_path}")  # fmt: skip
    report = json.loads((tmp_path / "metrics.json").read_text())
    assert report["matcher"] == "epipolar" and 0.1 <= report["threshold"] <= 0.9
    assert report["prg_checkpoint"] == "shipped" and "pose/mAP" in report["metrics"]
    assert len(read_predictions(tmp_path / "predictions.json").frames) == 2


def test_mvgnn_infer_turns_a_users_files_into_poses_and_pictures(monkeypatch, tmp_path):
    from mvgnn.data.datamodules import SyntheticDataModule
    from mvgnn.data.readers import load_shipped_rig, write_detections, write_rig_yaml
    from mvgnn.data.user_frames import frames_to_detections
    from mvgnn.infer import main

    scenes = SyntheticDataModule("shelf", test_size=3).dataset("test")
    frames = [scenes.frame(i) for i in range(3)]
    write_detections(tmp_path / "detections.json", frames_to_detections(frames))
    write_rig_yaml(load_shipped_rig("shelf"), tmp_path / "rig.yaml")
    run = tmp_path / "run"
    _run(monkeypatch, main, f"rig={tmp_path / 'rig.yaml'}",
         f"detections={tmp_path / 'detections.json'}", "pictures=2", "progress=false",
         "pipeline=epi_tri", f"hydra.run.dir={run}")  # fmt: skip
    poses = read_poses(run / "poses.json")
    assert poses.skeleton == "canonical15" and len(poses.frames) == 3
    assert poses.chain["pipeline"] == "epi_tri"
    assert sum(len(f.poses) for f in poses.frames) >= 1
    assert sorted(p.name for p in (run / "pictures").glob("*.png")) == [
        "frame_000000_scene.png", "frame_000000_views.png",
        "frame_000002_scene.png", "frame_000002_views.png",
    ]  # fmt: skip


def test_mvgnn_infer_bad_settings_name_the_key(tmp_path):
    from hydra import compose, initialize_config_module

    from mvgnn.infer import infer

    GlobalHydra.instance().clear()
    with initialize_config_module(config_module="mvgnn.conf", version_base="1.3"):
        cfg = compose("infer", ["rig=shelf", "detections=x.json", "evidence=photo"])
        cfg.paths.output_dir = str(tmp_path / "out")
        with pytest.raises(ValueError, match="evidence: 'photo' is not one of"):
            infer(cfg)
        cfg = compose("infer", ["rig=shelf", f"detections={tmp_path / 'none.json'}"])
        cfg.paths.output_dir = str(tmp_path / "out")
        with pytest.raises(ValueError, match=r"none\.json"):
            infer(cfg)
    assert not (tmp_path / "out").exists()


def test_mvgnn_demo_runs_on_a_tiny_config(monkeypatch, tmp_path, capsys):
    from mvgnn.demo import main

    _run(monkeypatch, main, "scenes=2", "people=1", f"data_root={tmp_path}", "pictures=false",
         f"hydra.run.dir={tmp_path / 'run'}")  # fmt: skip
    assert "Shipped MMG + CRG + triangulation + PRG on 2 synthetic" in capsys.readouterr().out


@pytest.mark.parametrize(
    ("overrides", "message"),
    [
        (["thresold=0.5"], "Could not override 'thresold'"),  # a typo: Hydra's struct config
        (["pipeline=epi_triangulation"], "Could not find 'pipeline/epi_triangulation'"),
        (["threshold=high", "matcher=epipolar"], "threshold: 'high' is not in"),
        (["matcher=magic"], "matcher: 'magic' is not one of"),
        (["matcher=epipolar", "prg_checkpoint=shipped:prg_magic"], "prg_checkpoint: no shipped"),
    ],
)
def test_bad_settings_name_the_key(overrides, message, tmp_path):
    from hydra import compose, initialize_config_module
    from hydra.errors import HydraException

    from mvgnn.evaluate import evaluate

    GlobalHydra.instance().clear()
    with (
        initialize_config_module(config_module="mvgnn.conf", version_base="1.3"),
        pytest.raises((HydraException, ValueError), match=message),
    ):
        cfg = compose("eval", ["data=synthetic_shelf", "data.test_size=1", *overrides])
        cfg.paths.output_dir = str(tmp_path)
        evaluate(cfg)


def test_mvgnn_bench_writes_the_documented_schema(monkeypatch, tmp_path):
    from mvgnn.bench import STAGES, main

    _run(monkeypatch, main, "people=[1,2]", "scenes=1", "repeats=1", "warmup=1",
         "volumetric_detector=null", "space_sizes=[8000,16000]", "matmul_size=256",
         "accuracy_scenes=2", "real_frames=2", "compile=false",
         f"hydra.run.dir={tmp_path}")  # fmt: skip
    report = json.loads((tmp_path / "bench.json").read_text())
    assert report["pipeline"]["compile"] is False
    assert {"machine", "threads", "stages", "total_graph_ms", "crg_queries",
            "volumetric_ms"} <= set(report)  # fmt: skip
    assert set(report["stages"]) == set(STAGES)
    for stage in STAGES:
        assert set(report["stages"][stage]) == {"1", "2"}
        assert all(ms >= 0 for ms in report["stages"][stage].values())
    assert report["threads"] == 1 and report["matmul_gflops"] > 0
    assert report["device"] == "cpu" and report["pipeline"]["device"] == "cpu"
    paper = {row["stage"]: row for row in report["paper_comparison"]}
    assert paper["mmg"]["paper_ms"] == 2.4 and paper["mmg"]["people"] == "2"
    assert paper["mmg"]["ratio"] == pytest.approx(report["stages"]["mmg"]["2"] / 2.4)
    assert paper["volumetric"]["ms"] is None  # not timed in this run
    # The chain's own FLOPs are counted; the graph stages are a part of the whole.
    assert report["gflop"]["total"]["2"] > 0
    assert report["total_graph_ms"]["2"] <= 2 * report["stages"]["total"]["2"] + 1
    assert set(report["space_scaling"]) == {"8000", "16000"}
    assert set(report["centre_accuracy"]) == {"chain"}  # no trained detector given
    assert 0 <= report["centre_accuracy"]["chain"]["mAP"] <= 100
    # The real Shelf frames where the data is there, else the reason they were skipped.
    shelf = report["centre_accuracy_shelf"]
    if (data_root() / "shelf" / "4d_association").exists():
        assert set(shelf) == {"chain"} and shelf["chain"]["frames"] == 2
    else:
        assert "not found" in shelf["skipped"]
    assert (tmp_path / "bench.md").read_text().startswith("Machine:")
    assert (tmp_path / "scaling.png").read_bytes()[:4] == b"\x89PNG"


@pytest.mark.slow
def test_mvgnn_bench_times_the_volumetric_detector_in_the_same_run(monkeypatch, tmp_path):
    from mvgnn.bench import main

    _run(monkeypatch, main, "people=[1]", "scenes=1", "repeats=1", "warmup=0",
         "volumetric_repeats=1", "space_sizes=[8000]", "flops=false", "matmul_size=256",
         "accuracy_scenes=3", "real_frames=2", f"hydra.run.dir={tmp_path}")  # fmt: skip
    report = json.loads((tmp_path / "bench.json").read_text())
    # The shipped (trained) detector by default: its accuracy beside the chain's.
    assert set(report["centre_accuracy"]) == {"chain", "volumetric"}
    if (data_root() / "shelf" / "4d_association").exists():
        assert set(report["centre_accuracy_shelf"]) == {"chain", "volumetric"}
    assert report["centre_accuracy"]["volumetric"]["frames"] == 3
    assert report["volumetric_ms"]["1"] > 0 and report["volumetric_voxels"] == 80 * 80 * 20
    scaled = report["space_scaling"]["8000"]
    assert scaled["volumetric_ms"] > 0 and scaled["volumetric_voxels"] == 80 * 80 * 20


def test_the_launcher_configs_compose():
    from hydra import compose, initialize_config_module

    GlobalHydra.instance().clear()
    with initialize_config_module(config_module="mvgnn.conf", version_base="1.3"):
        local = compose("eval", ["hydra/launcher=local_parallel"], return_hydra_config=True)
        slurm = compose("train", ["hydra/launcher=slurm"], return_hydra_config=True)
    assert local.hydra.launcher._target_.endswith("JoblibLauncher")
    assert local.hydra.launcher.n_jobs == 2 and local.torch_threads == 1
    assert slurm.hydra.launcher._target_.endswith("SlurmLauncher")
    assert slurm.hydra.launcher.gpus_per_node == 1 and slurm.hydra.launcher.tasks_per_node == 1


@pytest.mark.slow
def test_a_sweep_runs_its_jobs_in_parallel_processes(monkeypatch, tmp_path):
    from mvgnn.evaluate import main

    _run(monkeypatch, main, "-m", "hydra/launcher=local_parallel", "~pipeline",
         "data=synthetic_shelf", "data.test_size=2", "matcher=epipolar,ground_truth",
         "estimator=null",
         "progress=false", f"hydra.sweep.dir={tmp_path}")  # fmt: skip
    jobs = [
        f"{n}_data.test_size=2,data=synthetic_shelf,estimator=null,matcher={m},"
        "progress=False,~pipeline=null"
        for n, m in enumerate(("epipolar", "ground_truth"))
    ]
    reports = [json.loads((tmp_path / job / "metrics.json").read_text()) for job in jobs]
    assert [r["matcher"] for r in reports] == ["epipolar", "ground_truth"]
    assert reports[1]["metrics"]["match_f1"] == 100.0  # the oracle matcher
