"""The settings of a chain: the keys :func:`~mvgnn.pipeline.build.build_pipeline` reads
(:data:`PIPELINE_KEYS`), the pipeline presets of ``conf/pipeline/`` (:func:`preset_settings`,
the default chain :func:`default_settings`), a ``checkpoints.yaml``'s entries
(:func:`checkpoint_settings`) and a run config's keys (:func:`pipeline_settings`).
"""

from __future__ import annotations

import os
import re
from collections.abc import Iterable, Mapping
from pathlib import Path

#: The pipeline preset every app and :meth:`PosePipeline.shipped` run by default: the file
#: ``conf/pipeline/default.yaml``, which names the chain (its ``defaults`` list).
DEFAULT_PIPELINE = "default"

#: The settings :func:`build_pipeline` reads (``conf/pipeline_defaults.yaml``, shared by
#: mvgnn-eval, mvgnn-infer, mvgnn-demo and mvgnn-bench; the ``pipeline`` config group sets
#: them together). ``torch_threads`` is the apps' own key (one thread: their default).
PIPELINE_KEYS = (
    "matcher",
    "mmg_checkpoint",
    "threshold",
    "refiner",
    "refiner_checkpoint",
    "search",
    "estimator",
    "prg_checkpoint",
    "person_threshold",
    "device",
    "compile",
    "checkpoints",
    "torch_threads",
)

#: The refiner classes by name (``refiner``): the MLP-Baseline is CRG's system with its own
#: ``net:``, so the name only picks the shipped default of ``refiner_checkpoint: shipped``.
REFINERS = {
    "crg": "mvgnn.models.crg.CRGModule",
    "mlp_baseline": "mvgnn.models.crg.CRGModule",
}


# --- presets ---------------------------------------------------------------------------------


def _conf_dir():
    """The Hydra tree as installed (``mvgnn.conf``: ``conf/`` of the repository)."""
    from importlib.resources import files

    return files("mvgnn.conf")


def preset_settings(name: str = DEFAULT_PIPELINE) -> dict:
    """The :func:`build_pipeline` settings of pipeline preset ``name``
    (``conf/pipeline/<name>.yaml`` over ``conf/pipeline_defaults.yaml``): what ``mvgnn-eval
    pipeline=<name>`` composes, without Hydra's global state, so that it works inside and
    outside a Hydra app alike (a preset's ``defaults`` list names other presets, merged
    before its own keys unless ``_self_`` says otherwise)."""
    from omegaconf import OmegaConf

    merged = OmegaConf.merge(
        OmegaConf.create((_conf_dir() / "pipeline_defaults.yaml").read_text()),
        _preset(str(name), ()),
    )
    return {k: _plain(merged[k]) for k in PIPELINE_KEYS if k in merged}


def default_settings() -> dict:
    """The settings of the default chain (preset ``default``, see :data:`DEFAULT_PIPELINE`):
    ``build_pipeline(default_settings(), validation_frames=ValidationScenes.of_rig(frame))``
    is what ``mvgnn-infer`` runs without ``pipeline=...``."""
    return preset_settings(DEFAULT_PIPELINE)


def preset_chain(name: str) -> list[str]:
    """Preset ``name`` and the presets it includes, outermost first (``default`` ->
    ``["default", "realtime_seeded", "realtime"]``): what a poses file records as its
    chain's name."""
    from omegaconf import OmegaConf

    chain, todo = [], [str(name)]
    while todo:
        current = todo.pop(0)
        _preset(current, ())  # checks the name
        chain.append(current)
        node = OmegaConf.create((_conf_dir() / "pipeline" / f"{current}.yaml").read_text())
        todo += [e for e in (node.get("defaults") or []) if e != "_self_" and e not in chain]
    return chain


def _preset(name: str, outer: tuple[str, ...]):
    from omegaconf import OmegaConf

    folder = _conf_dir() / "pipeline"
    known = sorted(p.name[:-5] for p in folder.iterdir() if p.name.endswith(".yaml"))
    if name not in known:
        raise ValueError(f"pipeline: no preset {name!r}; presets: {known}")
    if name in outer:
        raise ValueError(f"pipeline: preset {name!r} includes itself ({' -> '.join(outer)})")
    node = OmegaConf.create((folder / f"{name}.yaml").read_text())
    defaults = list(node.pop("defaults", None) or [])
    if "_self_" not in defaults:  # Hydra's rule: its own keys last
        defaults.append("_self_")
    merged = OmegaConf.create()
    for entry in defaults:
        if entry == "_self_":
            merged = OmegaConf.merge(merged, node)
        elif isinstance(entry, str):
            merged = OmegaConf.merge(merged, _preset(entry, (*outer, name)))
        else:
            raise ValueError(
                f"pipeline: preset {name!r}: defaults entry {entry!r} is not another preset's "
                "name (mvgnn.pipeline.preset_settings reads only those)"
            )
    return merged


# --- checkpoints.yaml ------------------------------------------------------------------------


def _stage_keys(target: str, path: str) -> dict | None:
    """The settings a trained module of class ``target`` sets (None: no stage of the chain)."""
    refiners = {REFINERS["crg"]: "crg"}
    if target == "mvgnn.models.mmg.MMGModule":
        return {"matcher": "learned", "mmg_checkpoint": path}
    if target in refiners:
        return {"refiner": refiners[target], "refiner_checkpoint": path}
    if target == "mvgnn.models.prg.PRGModule":
        return {"prg_checkpoint": path}
    if target == "mvgnn.models.volumetric.VolumetricPoseModule":
        return {"estimator": {"name": "volumetric", "checkpoint": path}}
    return None


def _model_target(stage: str, outer: tuple[str, ...] = ()) -> str | None:
    """The ``_target_`` of model config ``conf/model/<stage>.yaml``, following its
    ``defaults`` list (``crg_fused_seeds`` -> ``crg_fused`` -> ``crg``); None if there is no
    such config."""
    import yaml

    if not re.fullmatch(r"[A-Za-z0-9_.-]+", stage) or stage in outer:
        return None
    file = _conf_dir() / "model" / f"{stage}.yaml"
    if not file.is_file():
        return None
    node = yaml.safe_load(file.read_text()) or {}
    if "_target_" in node:
        return str(node["_target_"])
    for entry in reversed(node.get("defaults") or []):
        if isinstance(entry, str) and entry != "_self_":
            target = _model_target(entry, (*outer, stage))
            if target is not None:
                return target
    return None


def checkpoint_settings(file: str | os.PathLike) -> dict:
    """The :func:`build_pipeline` settings a ``checkpoints.yaml`` gives (``mvgnn-train
    stages=[...]`` writes one into its run directory: stage -> checkpoint path).

    Each entry puts its module into the chain, by the class its stage's model config
    trains (``conf/model/<stage>.yaml`` ``_target_``, so ``crg_fused_seeds`` is a CRG):
    an MMG sets ``matcher: learned`` and ``mmg_checkpoint``; a CRG or MLP-Baseline
    ``refiner`` and ``refiner_checkpoint``; a PRG ``prg_checkpoint``; the volumetric pose
    regressor ``estimator: {name: volumetric, checkpoint: ...}``. A relative path is read
    from the file's folder.

    Raises:
        ValueError: naming ``checkpoints``, the file and the entry: a missing or unreadable
            file, a stage no model config names or that is no stage of the chain (the
            volumetric person detector), a stage that wrote no checkpoint, a path that does
            not exist, two entries for one stage.
    """
    import yaml

    path = Path(file).expanduser()
    where = f"checkpoints: {path}"
    if not path.is_file():
        raise ValueError(f"{where}: no such file (mvgnn-train stages=[...] writes one)")
    try:
        entries = yaml.safe_load(path.read_text())
    except (OSError, yaml.YAMLError) as error:
        raise ValueError(f"{where}: not readable as YAML ({error})") from None
    if not isinstance(entries, Mapping) or not entries:
        raise ValueError(f"{where}: expected a mapping stage -> checkpoint path, got {entries!r}")
    settings, owner = {}, {}
    for stage, value in entries.items():
        entry = f"{where}: entry {stage!r}"
        target = _model_target(str(stage))
        if target is None:
            raise ValueError(f"{entry}: no model config conf/model/{stage}.yaml names this stage")
        if value is None:
            raise ValueError(f"{entry}: no checkpoint (the stage wrote none)")
        checkpoint = Path(str(value)).expanduser()
        checkpoint = checkpoint if checkpoint.is_absolute() else path.parent / checkpoint
        if not checkpoint.is_file():
            raise ValueError(f"{entry}: {checkpoint} does not exist")
        keys = _stage_keys(target, str(checkpoint))
        if keys is None:
            raise ValueError(f"{entry}: a {target.rsplit('.', 1)[-1]} is no stage of the chain")
        for key in keys:
            if key in owner:
                raise ValueError(f"{entry}: sets {key} as entry {owner[key]!r} does")
            owner[key] = stage
        settings |= keys
    return settings


def resolve_checkpoints(settings: Mapping, keep: Iterable[str] = ()) -> dict:
    """``settings`` with its ``checkpoints`` file (:func:`checkpoint_settings`) put in: the
    file's entries replace the settings' values of the keys they set, except the keys in
    ``keep`` (``pipeline_settings`` keeps those given on the command line); ``checkpoints``
    is then None, so resolving twice changes nothing."""
    values = dict(settings)
    file = values.get("checkpoints")
    if not file:
        return values
    keep = set(keep)
    values |= {k: v for k, v in checkpoint_settings(file).items() if k not in keep}
    values["checkpoints"] = None
    return values


def _command_line_keys(cfg) -> set[str] | None:
    """The top-level keys set on the command line of the run ``cfg`` belongs to (its
    ``hydra.overrides.task``, or the running Hydra job's), None where unknown."""
    overrides = None
    hydra_node = cfg.get("hydra") if hasattr(cfg, "get") else None
    if hydra_node is not None:
        overrides = list(hydra_node.overrides.task)
    else:
        try:
            from hydra.core.hydra_config import HydraConfig
        except ImportError:  # pragma: no cover - hydra-core is a dependency
            return None
        if HydraConfig.initialized():
            job = HydraConfig.get()
            try:  # a Hydra job of this process that ended earlier is not this run
                mine = str(cfg["paths"]["output_dir"]) == str(job.runtime.output_dir)
            except Exception:
                mine = False
            overrides = list(job.overrides.task) if mine else None
    if overrides is None:
        return None
    return {re.split(r"[=.]", o.lstrip("+~"), maxsplit=1)[0] for o in overrides}


def pipeline_settings(cfg, command_line: Iterable[str] | None = None) -> dict:
    """The :func:`build_pipeline` settings of a run's config: its :data:`PIPELINE_KEYS`
    (as ``conf/pipeline_defaults.yaml``, the ``pipeline`` group and the command line set
    them), resolved to plain values.

    A ``checkpoints`` file is put in here (:func:`resolve_checkpoints`): its entries win over
    the config tree's values (``conf/pipeline_defaults.yaml``, the preset, an experiment),
    and a key given on the command line (or a sweep's parameter) wins over the file.
    ``command_line``: those keys where the caller knows them; default: read from the run
    (Hydra's task overrides), else none."""
    from omegaconf import OmegaConf

    def plain(value):
        return OmegaConf.to_container(value, resolve=True) if OmegaConf.is_config(value) else value

    values = {k: plain(cfg[k]) for k in PIPELINE_KEYS if k in cfg}
    if values.get("checkpoints"):
        given = _command_line_keys(cfg) if command_line is None else set(command_line)
        values = resolve_checkpoints(values, keep=given or ())
    return values


def _plain(node):
    try:
        from omegaconf import DictConfig, ListConfig, OmegaConf
    except ImportError:  # pragma: no cover - omegaconf comes with hydra-core
        return node
    if isinstance(node, (DictConfig, ListConfig)):
        return OmegaConf.to_container(node, resolve=True)
    return dict(node) if isinstance(node, Mapping) else node
