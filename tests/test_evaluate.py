"""mvgnn-eval: localisation and pose metrics from configs, predictions.json, bad settings named,
the sweep presets."""

from __future__ import annotations

import json

import lightning
import pytest
import torch
from hydra import compose, initialize_config_module
from hydra.core.global_hydra import GlobalHydra
from omegaconf import open_dict

from mvgnn.data.predictions import read_predictions
from mvgnn.evaluate import evaluate
from mvgnn.models.crg import CRGModule
from mvgnn.models.prg import PRGModule


def _compose(overrides, tmp_path=None):
    GlobalHydra.instance().clear()
    with initialize_config_module(config_module="mvgnn.conf", version_base="1.3"):
        cfg = compose(config_name="eval", overrides=overrides, return_hydra_config=True)
    if tmp_path is not None:
        with open_dict(cfg):
            cfg.paths.output_dir = str(tmp_path)
            cfg.overwrite = True  # these tests evaluate into one folder, one run after another
    return cfg


def _checkpoint(module, path):
    torch.save(
        {
            "state_dict": module.state_dict(),
            "hyper_parameters": dict(module.hparams),
            "pytorch-lightning_version": lightning.__version__,
        },
        path,
    )
    return str(path)


@pytest.fixture(autouse=True)
def _cache(tmp_path, monkeypatch):
    """Chosen thresholds go to the test's own folder, never the user's cache."""
    monkeypatch.setenv("MVGNN_CACHE", str(tmp_path / "cache"))


# The shipped Shelf rig: these tests need nothing outside the repo. No preset (~pipeline):
# these tests set the chain's keys one by one over conf/pipeline_defaults.yaml.
BARE = ["data=synthetic_shelf", "data.test_size=3", "frames=3", "progress=false"]
TINY = [*BARE, "~pipeline"]


def test_baseline_matchers_score_and_write_metrics(tmp_path):
    metrics = evaluate(_compose([*TINY, "matcher=ground_truth"], tmp_path))
    assert metrics["match_f1"] == pytest.approx(100.0)
    report = json.loads((tmp_path / "metrics.json").read_text())
    assert report["frames"] == 3 and report["matcher"] == "ground_truth"
    assert set(report["metrics"]) >= {"mAP", "mAR", "MPJPE", "match_f1"}
    epi = evaluate(_compose([*TINY, "matcher=epipolar", "threshold=0.7"], tmp_path))
    assert 0.0 <= epi["mAP"] <= 100.0


def test_refiner_with_search_overrides_counts_queries(tmp_path):
    ckpt = _checkpoint(CRGModule(net={"hidden_channels": 8}), tmp_path / "crg.ckpt")
    base = [*TINY, "matcher=ground_truth", f"refiner_checkpoint={ckpt}"]
    coarse = evaluate(_compose([*base, "search.tau0=300", "search.eps=100"], tmp_path))
    fine = evaluate(_compose([*base, "search.tau0=200", "search.eps=50"], tmp_path))
    # A smaller final step means more lattice points per proposal.
    assert fine["queries_per_frame"] > coarse["queries_per_frame"] > 0
    assert json.loads((tmp_path / "metrics.json").read_text())["search"]["eps"] == 50


def test_poses_with_prg_are_scored_and_written(tmp_path):
    prg = PRGModule(net={"hidden_channels": 8, "visual_embed": 8, "head_hidden": 8},
                    initial_estimator={"name": "ground_truth"})  # fmt: skip
    ckpt = _checkpoint(prg, tmp_path / "prg.ckpt")
    overrides = [*TINY, "matcher=ground_truth", f"prg_checkpoint={ckpt}"]
    metrics = evaluate(_compose([*overrides, "estimator.name=ground_truth"], tmp_path))
    # An untrained PRG starts at a zero offset: the oracle poses come back exact.
    assert metrics["pose/MPJPE"] == pytest.approx(0.0, abs=1e-3)
    assert metrics["initial/MPJPE"] == pytest.approx(0.0, abs=1e-3)
    report = json.loads((tmp_path / "metrics.json").read_text())
    assert report["prg_checkpoint"] == ckpt and report["estimator"] == {"name": "ground_truth"}
    predictions = read_predictions(tmp_path / "predictions.json", num_frames=None)
    assert predictions.joints == "canonical15" and len(predictions.frames) == 3
    none = evaluate(_compose([*TINY, "matcher=epipolar", "estimator=null"], tmp_path))
    assert "pose/mAP" not in none


def test_shipped_modules_run_offline(tmp_path):
    shipped = ["mmg_checkpoint=shipped", "refiner_checkpoint=shipped", "prg_checkpoint=shipped"]
    metrics = evaluate(_compose([*TINY, *shipped], tmp_path))
    report = json.loads((tmp_path / "metrics.json").read_text())
    predictions = (tmp_path / "predictions.json").read_text()
    again = evaluate(_compose([*TINY, *shipped], tmp_path / "again"))
    # The same input gives the same output: nothing in evaluation is drawn at random.
    assert (tmp_path / "again" / "predictions.json").read_text() == predictions

    def timeless(m):
        return {k: v for k, v in m.items() if "ms/" not in k and "ms_per" not in k}

    assert timeless(again) == timeless(metrics)
    assert report["matcher"] == "learned" and report["prg_checkpoint"] == "shipped"
    assert report["search"]["mode"] == "paper" and metrics["queries_per_frame"] > 0
    assert 0.0 <= metrics["pose/mAP"] <= 100.0 and metrics["ms/prg"] > 0
    mlp = [
        "matcher=epipolar",
        "refiner=mlp_baseline",
        "refiner_checkpoint=shipped",
        "estimator=null",
    ]
    evaluate(_compose([*TINY, *mlp], tmp_path))
    assert json.loads((tmp_path / "metrics.json").read_text())["refiner"] == "mlp_baseline"
    with pytest.raises(ValueError, match="refiner_checkpoint: no shipped checkpoint 'nothing'"):
        evaluate(_compose([*TINY, "matcher=epipolar", "refiner_checkpoint=shipped:nothing"]))


@pytest.mark.parametrize(
    ("overrides", "message"),
    [
        (["matcher=epipolar", "estimator=null", "prg_checkpoint=x.ckpt"], "prg_checkpoint: PRG"),
        (["matcher=epipolar", "estimator.name=magic"], "name .magic. is not one of"),
        (["matcher=learned"], "mmg_checkpoint: required"),
        (["matcher=magic"], "matcher: 'magic'"),
        (["matcher=epipolar", "threshold=2"], "threshold: 2"),
        (["matcher=epipolar", "refiner=other", "refiner_checkpoint=x.ckpt"], "refiner: 'other'"),
    ],
)
def test_bad_settings_name_the_key(overrides, message, tmp_path):
    with pytest.raises(ValueError, match=message):
        evaluate(_compose([*TINY, *overrides], tmp_path))


def test_search_eps_larger_than_tau0_is_refused(tmp_path):
    ckpt = _checkpoint(CRGModule(net={"hidden_channels": 8}), tmp_path / "crg.ckpt")
    cfg = _compose(
        [*TINY, "matcher=epipolar", f"refiner_checkpoint={ckpt}", "search.eps=400"], tmp_path
    )
    with pytest.raises(ValueError, match=r"search\.eps: 400.* larger than search\.tau0"):
        evaluate(cfg)


def test_fewer_views_of_the_same_frames(tmp_path):
    base = [*TINY, "matcher=ground_truth", "estimator.name=ground_truth"]
    five = evaluate(_compose(base, tmp_path))
    three = evaluate(_compose([*base, "views=[0,2,4]"], tmp_path))
    report = json.loads((tmp_path / "metrics.json").read_text())
    assert report["views"] == ["0", "2", "4"]
    # The same people, seen by fewer cameras: the GT association finds no more of them.
    assert three["mAR"] <= five["mAR"] + 1e-9
    by_name = evaluate(_compose([*base, "views=['0','2','4']"], tmp_path))
    assert by_name["mAR"] == pytest.approx(three["mAR"])
    with pytest.raises(ValueError, match="views: 'nine' is not a view"):
        evaluate(_compose([*base, "views=[0,nine]"], tmp_path))
    with pytest.raises(ValueError, match="fewer than 2 views"):
        evaluate(_compose([*base, "views=[1]"], tmp_path))


@pytest.mark.parametrize("preset", ["crg_search_sweep", "crg_shrink_sweep", "views_sweep"])
def test_sweep_presets_compose_as_multiruns(preset):
    cfg = _compose([f"experiment={preset}", "matcher=epipolar"])
    assert cfg.hydra.mode.name == "MULTIRUN"
    params = cfg.hydra.sweeper.params
    if preset == "views_sweep":
        assert list(params) == ["views"] and params.views.count("],[") == 2
    else:
        assert all(key.startswith("search.") for key in params)
    assert cfg.data._target_.endswith("SyntheticDataModule")


def test_without_a_pipeline_the_default_chain_runs(tmp_path):
    from mvgnn.pipeline import default_settings

    metrics = evaluate(_compose([*BARE, "compile=false"], tmp_path))
    report = json.loads((tmp_path / "metrics.json").read_text())
    chain = default_settings()
    assert report["matcher"] == "learned" and report["mmg_checkpoint"] == chain["mmg_checkpoint"]
    assert (
        report["refiner"] == "crg" and report["refiner_checkpoint"] == chain["refiner_checkpoint"]
    )
    assert report["search"]["pair_seed_gap"] == chain["search"]["pair_seed_gap"] == 200.0
    assert report["prg_checkpoint"] == "shipped" and 0.0 <= metrics["pose/mAP"] <= 100.0


def test_bare_eval_on_the_real_shelf_frames_runs(tmp_path, data_dir):
    # mvgnn-eval data=shelf failed with "mmg_checkpoint: required" before the default chain.
    overrides = ["data=shelf", f"data.root={data_dir}", "frames=3", "progress=false",
                 "compile=false"]  # fmt: skip
    metrics = evaluate(_compose(overrides, tmp_path))
    assert (
        "pcp/average" in metrics
        and json.loads((tmp_path / "metrics.json").read_text())["refiner_checkpoint"]
        == "shipped:crg_fused_seeds"
    )


def test_a_checkpoints_file_of_a_training_run_is_evaluated(tmp_path):
    import yaml

    from mvgnn.assets import checkpoint_path

    run = tmp_path / "train"
    run.mkdir()
    listed = {"mmg": str(checkpoint_path("mmg")), "prg": str(checkpoint_path("prg"))}
    (run / "checkpoints.yaml").write_text(yaml.safe_dump(listed))
    overrides = [
        *TINY,
        "matcher=epipolar",
        "threshold=0.5",
        f"checkpoints={run / 'checkpoints.yaml'}",
    ]
    evaluate(_compose(overrides, tmp_path))
    report = json.loads((tmp_path / "metrics.json").read_text())
    # matcher=epipolar was given on the command line: it wins over the file's MMG.
    assert report["matcher"] == "epipolar" and report["mmg_checkpoint"] is None
    assert report["prg_checkpoint"] == listed["prg"]
    assert report["checkpoints"] == str(run / "checkpoints.yaml")
    evaluate(
        _compose([*TINY, "threshold=0.5", f"checkpoints={run / 'checkpoints.yaml'}"], tmp_path)
    )
    report = json.loads((tmp_path / "metrics.json").read_text())
    assert report["matcher"] == "learned" and report["mmg_checkpoint"] == listed["mmg"]
