"""The default chain is named in one place (conf/pipeline/default.yaml) and every entry point
runs it: the bare apps, ``PosePipeline.shipped(rig=frame)``, ``default_settings()``; the
named presets and the older ``shipped`` arguments still give their own chains."""

from __future__ import annotations

from pathlib import Path

import pytest
import torch
import yaml
from hydra import compose, initialize_config_dir

from mvgnn.assets import checkpoint_path
from mvgnn.pipeline import (
    DEFAULT_PIPELINE,
    PosePipeline,
    ValidationScenes,
    default_settings,
    pipeline_settings,
    preset_settings,
)

CONF = Path(__file__).resolve().parents[1] / "conf"
PRESETS = sorted(p.stem for p in (CONF / "pipeline").glob("*.yaml"))
APP_KEYS = ("torch_threads",)  # each app's own key, not a preset's


@pytest.fixture(autouse=True)
def _cache(tmp_path, monkeypatch):
    monkeypatch.setenv("MVGNN_CACHE", str(tmp_path / "cache"))


def _settings(app: str, *overrides: str) -> dict:
    extra = ["rig=shelf", "detections=x.json"] if app == "infer" else []
    with initialize_config_dir(config_dir=str(CONF), version_base="1.3"):
        cfg = compose(app, overrides=[*extra, *overrides])
    return {k: v for k, v in pipeline_settings(cfg).items() if k not in APP_KEYS}


def _without(settings: dict, *keys: str) -> dict:
    return {k: v for k, v in settings.items() if k not in keys}


def test_the_default_chain_is_named_once_and_is_realtime_seeded():
    assert DEFAULT_PIPELINE == "default"
    default = yaml.safe_load((CONF / "pipeline" / "default.yaml").read_text())
    assert default == {"defaults": ["realtime_seeded", "_self_"]}
    assert default_settings() == preset_settings("realtime_seeded")
    chain = default_settings()
    assert chain["mmg_checkpoint"] == "shipped:mmg_long" and chain["compile"] is True
    assert chain["refiner_checkpoint"] == "shipped:crg_fused_seeds"
    assert chain["search"]["pair_seed_gap"] == 200.0 and chain["threshold"] == "auto"


@pytest.mark.parametrize("app", ["eval", "bench", "demo"])
def test_every_bare_app_runs_the_default_chain(app):
    bare = _settings(app)
    # The demo compiles nothing (its few hundred frames would not repay the compile).
    compile_key = ("compile",) if app == "demo" else ()
    assert _without(bare, *compile_key) == _without(default_settings(), *compile_key)
    assert _without(bare, *compile_key) == _without(
        _settings(app, "pipeline=realtime_seeded"), *compile_key
    )


@pytest.mark.parametrize("name", PRESETS)
def test_preset_settings_compose_as_hydra_does(name):
    # preset_settings reads the YAML itself (no Hydra global state): the same values.
    assert preset_settings(name) == _settings("eval", f"pipeline={name}")


def test_no_preset_is_the_bare_keys_and_a_bad_name_is_named():
    bare = _settings("eval", "~pipeline")
    assert bare["matcher"] == "learned" and bare["mmg_checkpoint"] is None
    assert bare["compile"] is False and bare["refiner_checkpoint"] is None
    with pytest.raises(ValueError, match=r"pipeline: no preset 'fast'; presets: .*'epi_tri'"):
        preset_settings("fast")


def _state(module) -> dict:
    return {k: v.clone() for k, v in module.state_dict().items()}


def _same_weights(module, name: str) -> bool:
    saved = torch.load(checkpoint_path(name), map_location="cpu", weights_only=False)
    state = module.state_dict()
    return set(saved["state_dict"]) == set(state) and all(
        torch.equal(saved["state_dict"][k], v) for k, v in state.items()
    )


def _rig_frame():
    from mvgnn.data.datamodules import SyntheticDataModule

    return SyntheticDataModule("shelf", test_size=1).dataset("test").frame(0)


def test_shipped_with_a_rig_builds_the_default_chain(monkeypatch):
    import mvgnn
    from mvgnn.models.mmg import MMGModule

    chosen = []
    original = MMGModule.choose_threshold

    def spy(self, frames, *args, **kwargs):
        chosen.append(len(frames))
        return original(self, frames[:5], *args, **kwargs)  # 5 scenes: the test's time

    monkeypatch.setattr(MMGModule, "choose_threshold", spy)
    frame = _rig_frame()
    pipeline = mvgnn.PosePipeline.shipped(rig=frame, compile=False)
    assert chosen == [100]  # chosen on 100 scenes of the rig
    assert _same_weights(pipeline.matcher, "mmg_long")
    assert _same_weights(pipeline.refiner, "crg_fused_seeds")
    assert _same_weights(pipeline.prg, "prg")
    assert pipeline.refiner.search_settings.pair_seed_rays == "all"
    assert pipeline.torch_threads == 1 and pipeline.refiner._compiled_dense is None
    out = pipeline(frame)
    assert out.poses.shape[1:] == (15, 3) and torch.isfinite(out.poses).all()
    # Without a rig there are no scenes to choose on: the module's own threshold.
    plain = PosePipeline.shipped(compile=False)
    assert plain.matcher.hparams.threshold == 0.5 and len(chosen) == 1


def test_the_older_shipped_arguments_build_the_older_chains():
    mmg = PosePipeline.shipped("mmg")
    assert _same_weights(mmg.matcher, "mmg") and _same_weights(mmg.refiner, "crg")
    assert mmg.matcher.hparams.threshold == 0.4 and mmg.refiner._compiled_dense is None
    assert mmg.refiner.search_settings.pair_seed_gap == 0  # the checkpoint's search
    epi = PosePipeline.shipped("epipolar", prg=False)
    assert epi.matcher.hparams.matcher == "epipolar" and epi.matcher.hparams.threshold == 0.8
    assert epi.refiner is None and epi.prg is None
    bare = PosePipeline.shipped(refiner=False, prg=False, compile=False)
    assert bare.refiner is None and bare.prg is None and _same_weights(bare.matcher, "mmg_long")
    tri = PosePipeline.shipped(preset="epi_tri", threshold=0.7)
    assert tri.matcher.hparams.matcher == "epipolar" and tri.matcher.hparams.threshold == 0.7
    with pytest.raises(ValueError, match="give a preset or a matcher, not both"):
        PosePipeline.shipped("mmg", preset="epi_tri")
    with pytest.raises(ValueError, match="is not mmg or epipolar"):
        PosePipeline.shipped("magic")


def test_validation_scenes_of_a_data_module_are_its_own():
    from mvgnn.data.datamodules import SyntheticDataModule
    from mvgnn.pipeline.threshold import _fingerprint

    data = SyntheticDataModule("shelf", sampler={"max_people": 2}, val_seed=3)
    described = ValidationScenes.of_data(data, num_scenes=3)
    assert described.seed == 3 and described.sampler is data.sampler
    assert _fingerprint(described()) == _fingerprint(data.validation_scenes(3))
    rig = ValidationScenes.of_rig(described()[0], num_scenes=3)
    assert rig.fingerprint()["cameras"] == described.fingerprint()["cameras"]
