"""SearchSettings: the one record of CRG's search settings, in the configs and the code."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import pytest
import yaml
from hydra import compose, initialize_config_module
from hydra.errors import ConfigCompositionException
from omegaconf import OmegaConf

from mvgnn.models.search import SEARCH_DEFAULTS, SearchSettings

CONF = Path(__file__).resolve().parents[2] / "conf"
FIELDS = [f.name for f in dataclasses.fields(SearchSettings)]


def _train(*overrides: str):
    with initialize_config_module(config_module="mvgnn.conf", version_base="1.3"):
        return compose("train", overrides=list(overrides))


@pytest.mark.parametrize("model", ["crg", "crg_official", "crg_fused", "mlp_baseline"])
def test_the_model_configs_take_the_dataclass_defaults(model):
    cfg = _train(f"model={model}")
    search = OmegaConf.to_container(cfg.model.search)
    assert list(search) == FIELDS
    own = yaml.safe_load((CONF / "model" / f"{model}.yaml").read_text()).get("search") or {}
    assert search == {**SEARCH_DEFAULTS, **own}
    assert OmegaConf.get_type(cfg.model.search) is SearchSettings


def test_a_model_override_is_typed_and_named():
    assert _train("model=crg", "model.search.r0=250").model.search.r0 == 250.0
    with pytest.raises(ConfigCompositionException, match=r"r0"):
        _train("model=crg", "model.search.r0=wide")
    with pytest.raises(ConfigCompositionException, match=r"epsilon"):
        _train("model=crg", "model.search.epsilon=10")
    # Forced in with +, a key the dataclass lacks is refused when the module is built.
    cfg = _train("model=crg", "+model.search.epsilon=10")
    with pytest.raises(ValueError, match=r"unknown model\.search keys \['epsilon'\]"):
        SearchSettings.from_mapping(OmegaConf.to_container(cfg.model.search))


def test_the_chains_overrides_name_every_setting_and_no_other():
    chain = yaml.safe_load((CONF / "pipeline_defaults.yaml").read_text())["search"]
    assert list(chain) == FIELDS and set(chain.values()) == {None}
    for preset in (CONF / "pipeline").glob("*.yaml"):
        keys = set((yaml.safe_load(preset.read_text()) or {}).get("search") or {})
        assert keys <= set(FIELDS), preset.name


def test_from_mapping_fills_defaults_and_names_the_bad_key():
    settings = SearchSettings.from_mapping({"r0": 250.0})
    assert settings.r0 == 250.0 and settings.tau0 == SEARCH_DEFAULTS["tau0"]
    assert settings.to_dict() == {**SEARCH_DEFAULTS, "r0": 250.0}
    with pytest.raises(ValueError, match=r"unknown search keys \['radius'\]"):
        SearchSettings.from_mapping({"radius": 1.0}, "search")
    with pytest.raises(ValueError, match=r"search\.eps: .* larger than search\.tau0"):
        SearchSettings.from_mapping({"eps": 300.0}, "search")
