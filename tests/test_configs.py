"""The Hydra tree (conf/): every app composes with every option of every group and every
experiment preset; configs inherit through defaults lists instead of copies; the initial-pose
estimators are ``_target_`` configs; a sweep's job folders are named by their overrides and
``mvgnn-collect-sweep`` gathers them."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import pytest
import yaml
from hydra import compose, initialize_config_module
from hydra.core.global_hydra import GlobalHydra
from omegaconf import OmegaConf

CONF = Path(__file__).resolve().parent.parent / "conf"
APPS = ("train", "eval", "infer", "demo", "bench")
# Each experiment preset belongs to the app it configures (a new preset must be listed).
EXPERIMENTS = {"shipped_modules": "train", "realtime_modules": "train", "table3": "eval",
               "table4": "eval", "views_sweep": "eval", "crg_search_sweep": "eval",
               "crg_shrink_sweep": "eval", "panoptic_100": "eval"}  # fmt: skip
# Options that need a value no config gives.
NEEDS = {("data", "synthetic"): ["data.rig=campus"]}
SYNTHETIC = ("synthetic_shelf", "synthetic_campus", "synthetic_panoptic")


@pytest.fixture
def hydra_conf():
    """An initialised Hydra on mvgnn.conf: ``(compose(app, overrides), options(group))``."""
    GlobalHydra.instance().clear()
    with initialize_config_module(config_module="mvgnn.conf", version_base="1.3"):
        loader = GlobalHydra.instance().config_loader()

        def make(app, overrides=()):
            return compose(app, list(overrides), return_hydra_config=True)

        yield make, lambda group: sorted(loader.get_group_options(group))
    GlobalHydra.instance().clear()


def _groups(cfg) -> list[str]:
    """The config groups of an app's defaults list (Hydra's own left out: ``hydra`` is
    ``conf/hydra/default.yaml`` in every app), and its launcher."""
    choices = OmegaConf.to_container(cfg.hydra.runtime.choices)
    assert choices["hydra"] == "default"
    return [*sorted(g for g in choices if not g.startswith("hydra")), "hydra/launcher"]


@pytest.mark.parametrize("app", APPS)
def test_every_app_composes_with_every_option_of_every_group(app, hydra_conf):
    make, options = hydra_conf
    groups = _groups(make(app))
    assert "paths" in groups and ("data" in groups) == (app in ("train", "eval"))
    composed = 0
    for group in groups:
        names = options(group)
        assert names, group
        for name in names:
            if group == "experiment" and EXPERIMENTS[name] != app:
                continue
            cfg = make(app, [f"{group}={name}", *NEEDS.get((group, name), [])])
            assert cfg.hydra.runtime.choices[group] == name
            OmegaConf.to_container(cfg, resolve=False, throw_on_missing=False)
            composed += 1
    assert composed > len(groups)


def test_every_experiment_preset_is_listed_and_composes_for_its_app(hydra_conf):
    make, options = hydra_conf
    assert set(options("experiment")) == set(EXPERIMENTS)
    assert sorted(p.stem for p in (CONF / "experiment").glob("*.yaml")) == sorted(EXPERIMENTS)
    for name, app in EXPERIMENTS.items():
        cfg = make(app, [f"experiment={name}"])
        sweep = OmegaConf.select(cfg, "hydra.sweeper.params")
        assert (cfg.hydra.mode is not None and cfg.hydra.mode.name == "MULTIRUN") == bool(sweep)


def test_pose_stages_compose_over_every_pipeline(hydra_conf):
    make, options = hydra_conf
    for pipeline in options("pipeline"):
        for stage in options("pose_stage"):
            cfg = make("eval", [f"pipeline={pipeline}", f"pose_stage={stage}"])
            assert cfg.estimator.name is None and cfg.estimator._target_


# ------------------------------------------------------------------------- inheritance


def _file(group: str, name: str) -> dict:
    return yaml.safe_load((CONF / group / f"{name}.yaml").read_text())


@pytest.mark.parametrize("name", SYNTHETIC)
def test_synthetic_rigs_inherit_the_generic_config_and_state_only_what_differs(name, hydra_conf):
    make, _ = hydra_conf
    own = _file("data", name)
    assert own.pop("defaults") == ["synthetic", "_self_"]
    assert "_target_" not in own and "space" not in own  # nothing copied
    generic = OmegaConf.to_container(make("train", ["data=synthetic"]).data)
    rig = OmegaConf.to_container(make("train", [f"data={name}"]).data)
    assert rig == OmegaConf.to_container(OmegaConf.merge(generic, own))
    assert list(rig) == list(generic)  # same keys, same order
    assert {k for k in rig if rig[k] != generic[k]} == set(own)  # every key stated differs


def test_the_named_rigs_hold_their_documented_settings(hydra_conf):
    make, _ = hydra_conf
    data = {n: make("train", [f"data={n}"]).data for n in SYNTHETIC}
    assert [data[n].rig for n in SYNTHETIC] == ["shelf", "campus", data["synthetic_panoptic"].rig]
    assert [data[n].sampler.max_people for n in SYNTHETIC] == [5, 9, 5]
    assert data["synthetic_panoptic"].z_up and len(data["synthetic_panoptic"].cameras) == 5
    assert [data[n].test_size for n in SYNTHETIC] == [500, 500, 300]


def test_derived_configs_name_their_base(hydra_conf):
    """Configs that are another with a few changes say so in their defaults list."""
    make, _ = hydra_conf
    tensorboard = make("train", ["logger=tensorboard"]).logger
    assert tensorboard.csv == make("train", ["logger=csv"]).logger.csv
    assert _file("logger", "tensorboard")["defaults"][0] == "csv"
    for sweep in ("crg_search_sweep", "crg_shrink_sweep", "views_sweep"):
        assert _file("experiment", sweep)["defaults"][0] == "panoptic_100"
        cfg = make("eval", [f"experiment={sweep}"])
        assert cfg.frames == 100 and cfg.data.test_size == 100
        assert cfg.hydra.runtime.choices.data == "synthetic_panoptic"


# ------------------------------------------------------------------------- estimators


def test_estimator_specs_by_target_and_by_name():
    from mvgnn.models.estimators import (
        ESTIMATORS,
        GroundTruthPoseEstimator,
        build_estimator,
    )
    from mvgnn.models.heatmap_fusion import HeatmapFusionPoseEstimator
    from mvgnn.models.initial_pose import TriangulationPoseEstimator

    built = build_estimator({"_target_": ESTIMATORS["heatmap_fusion"]})
    assert isinstance(built, HeatmapFusionPoseEstimator)
    spec = {"name": None, "_target_": ESTIMATORS["triangulation"], "radius_mm": 300.0}
    assert isinstance(build_estimator(spec), TriangulationPoseEstimator)
    assert isinstance(build_estimator("ground_truth"), GroundTruthPoseEstimator)
    with pytest.raises(ValueError, match=r"both name 'heatmap_fusion' and _target_ .* give one"):
        build_estimator({"name": "heatmap_fusion", "_target_": ESTIMATORS["triangulation"]})
    with pytest.raises(ValueError, match=r"_target_ 'mvgnn.nope.Estimator' cannot be imported"):
        build_estimator({"_target_": "mvgnn.nope.Estimator"})
    with pytest.raises(ValueError, match=r"ground_truth: .*takes no arguments"):
        build_estimator({"name": "ground_truth", "radius_mm": 1.0})
    with pytest.raises(ValueError, match="volumetric needs a checkpoint"):
        build_estimator({"_target_": ESTIMATORS["volumetric"]})


@pytest.mark.parametrize("stage", ["triangulation", "heatmap_fusion", "volumetric"])
def test_pose_stage_configs_are_targets_and_the_name_form_still_works(stage, hydra_conf):
    from mvgnn.models.estimators import ESTIMATORS, build_estimator

    make, _ = hydra_conf
    spec = make("eval", [f"pose_stage={stage}"]).estimator
    assert spec._target_ == ESTIMATORS[stage]
    by_target = build_estimator(OmegaConf.to_container(spec))
    checkpoint = ["+estimator.checkpoint=shipped"] if stage == "volumetric" else []
    named = make("eval", [f"estimator.name={stage}", *checkpoint]).estimator
    by_name = build_estimator(OmegaConf.to_container(named))
    assert type(by_target) is type(by_name)
    # A name given over a pose stage's _target_: one line naming both.
    mixed = make("eval", [f"pose_stage={stage}", "estimator.name=ground_truth"]).estimator
    with pytest.raises(ValueError, match=r"both name 'ground_truth' and _target_"):
        build_estimator(OmegaConf.to_container(mixed))


# ------------------------------------------------------------------ sweeps and their folders


def _app(monkeypatch, module: str, *argv: str) -> None:
    import importlib

    GlobalHydra.instance().clear()
    monkeypatch.setattr(sys, "argv", ["mvgnn", *argv])
    try:
        importlib.import_module(module).main()
    finally:
        GlobalHydra.instance().clear()


def test_a_sweeps_job_folders_are_named_by_their_overrides_and_collected(
    monkeypatch, tmp_path, capsys
):
    from mvgnn.sweeps import main

    sweep = tmp_path / "sweep"
    _app(monkeypatch, "mvgnn.evaluate", "-m", "~pipeline", "data=synthetic_shelf",
         "data.test_size=2", "matcher=epipolar,ground_truth", "estimator=null", "progress=false",
         f"hydra.sweep.dir={sweep}")  # fmt: skip
    name = "{}_data.test_size=2,data=synthetic_shelf,estimator=null,matcher={},progress=False,"
    matchers = ("epipolar", "ground_truth")
    jobs = [name.format(n, m) + "~pipeline=null" for n, m in enumerate(matchers)]
    # Hydra's sweeper writes the overrides back as values: False, ~pipeline=null.
    assert sorted(p.name for p in sweep.iterdir() if p.is_dir()) == jobs
    capsys.readouterr()
    out = tmp_path / "table.md"
    main([str(sweep), "--out", str(out), "--columns", "match_f1"])
    lines = out.read_text().splitlines()
    assert lines[2] == "| matcher | match_f1 |"
    assert capsys.readouterr().out.strip() == out.read_text().strip()
    rows = [line.split(" | ")[0].strip("| ") for line in lines[4:]]
    assert rows == ["epipolar", "ground_truth"]  # job order
    assert lines[5].endswith("| 100.00 |")  # the oracle matcher
    # The script under experiments/ is the same command.
    import runpy

    monkeypatch.setattr(sys, "argv", ["collect_sweep.py", str(sweep)])
    runpy.run_path(str(CONF.parent / "experiments" / "collect_sweep.py"), run_name="__main__")
    assert "| matcher |" in capsys.readouterr().out
    with pytest.raises(SystemExit) as exit_:
        main([str(tmp_path / "none")])
    assert exit_.value.code == 1 and "mvgnn-collect-sweep: error:" in capsys.readouterr().err


def test_collect_sweep_orders_jobs_by_number_whatever_their_folder_names(tmp_path):
    from mvgnn.sweeps import collect

    (tmp_path / "multirun.yaml").write_text(yaml.safe_dump({"hydra": {"sweeper": {"params": {}}}}))
    metrics = {"AP@50": 1.0, "AP@100": 1.0, "AP@150": 1.0, "mAP": 1.0, "mAR": 1.0,
               "MPJPE": 1.0, "match_f1": 1.0, "queries_per_frame": float("nan"),
               "ms_per_frame": 1.0}  # fmt: skip
    for name, num, value in (("10_k=c", 10, "c"), ("2", 2, "b"), ("k=a", 1, "a")):
        job = tmp_path / name
        (job / ".hydra").mkdir(parents=True)
        (job / ".hydra" / "overrides.yaml").write_text(yaml.safe_dump([f"k={value}"]))
        (job / ".hydra" / "hydra.yaml").write_text(yaml.safe_dump({"hydra": {"job": {"num": num}}}))
        (job / "metrics.json").write_text(json.dumps({"metrics": metrics}))
    keys, rows, _ = collect(tmp_path)
    assert keys == ["k"] and [row[0] for row in rows] == ["a", "b", "c"]


def test_the_mlp_baseline_is_crg_with_another_net_from_the_net_group(hydra_conf):
    make, options = hydra_conf
    assert {"crg", "mlp_baseline"} <= set(options("model/net"))
    crg = OmegaConf.to_container(make("train", ["model=crg"]).model)
    mlp = OmegaConf.to_container(make("train", ["model=mlp_baseline"]).model)
    swapped = OmegaConf.to_container(make("train", ["model=crg", "model/net=mlp_baseline"]).model)
    assert mlp == swapped
    assert crg.pop("net")["_target_"] == "mvgnn.models.crg.CRGNet"
    assert mlp.pop("net")["_target_"] == "mvgnn.models.mlp_baseline.MLPBaselineNet"
    assert mlp == crg
