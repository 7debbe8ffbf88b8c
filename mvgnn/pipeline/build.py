"""Building a chain from its settings (:func:`build_pipeline`): loading each stage's module
from its checkpoint, choosing the threshold, placing the networks (:func:`pipeline_device`).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence

import torch

from mvgnn.checkpoints import checkpoint_file, load_module
from mvgnn.data.frame import Frame
from mvgnn.pipeline.chain import PosePipeline, _check_threads, _scoped_threads
from mvgnn.pipeline.settings import PIPELINE_KEYS, REFINERS, _plain, resolve_checkpoints
from mvgnn.pipeline.threshold import choose_threshold


def build_pipeline(
    settings: Mapping, *, validation_frames: Callable[[], Sequence[Frame]] | None = None
) -> PosePipeline:
    """The pipeline a configuration describes, each stage by name or checkpoint.

    ``settings`` (a mapping or a DictConfig; missing keys take these defaults, which are
    not the default chain: that is :func:`default_settings`):

    * ``matcher``: ``learned`` (an MMG, ``mmg_checkpoint``), ``epipolar`` or
      ``ground_truth`` (the baselines).
    * ``threshold``: the clustering threshold in [0, 1]; ``None`` the module's; ``"auto"``
      the one with the best matching F1 on ``validation_frames()`` (synthetic scenes of the
      rig, best a :class:`ValidationScenes`: :func:`choose_threshold`, cached on disk).
    * ``refiner`` (``crg`` | ``mlp_baseline``) and ``refiner_checkpoint`` (None: the
      triangulated centres as they are); ``search``: CRG search settings to override.
    * ``estimator``: a spec of :func:`~mvgnn.models.estimators.build_estimator` (default
      ``{"name": "triangulation"}``; None: the pipeline only localises);
      ``prg_checkpoint`` (None: no PRG) and ``person_threshold``.
    * ``checkpoints``: a ``checkpoints.yaml`` of ``mvgnn-train stages=[...]``, whose entries
      set the keys of their stages (:func:`checkpoint_settings`) over this mapping's
      (:func:`pipeline_settings` lets the command line win).
    * ``device``: where the networks run (default ``cpu``; ``cuda``, ``cuda:N``), see
      :meth:`PosePipeline.to`.
    * ``compile``: ``True`` runs the refiner's scoring network and evidence reads (CRG's,
      the chain's hot spot) through ``torch.compile``
      (:meth:`~mvgnn.models.crg.CentreScorerModule.compile_scorer`: its first frames
      compile; eagerly, after one warning, where compiling does not work); default ``False``.
    * ``torch_threads``: the intra-op threads each frame runs with (default 1; None: the
      caller's), see :class:`PosePipeline`; the build runs with them too.

    A checkpoint is a local file or ``shipped`` / ``shipped:NAME``
    (:func:`~mvgnn.checkpoints.shipped_checkpoint`), loaded by
    :func:`~mvgnn.checkpoints.load_module` (a URL is refused unread).
    Errors name the key that is wrong.
    """
    unknown = set(settings) - set(PIPELINE_KEYS)
    if unknown:
        raise ValueError(f"pipeline: unknown keys {sorted(unknown)}; known: {list(PIPELINE_KEYS)}")
    settings = resolve_checkpoints(settings)
    threads = _check_threads(settings.get("torch_threads", 1))
    with _scoped_threads(threads):
        return _build(settings, validation_frames, threads)


def _build(settings: dict, validation_frames, threads: int | None) -> PosePipeline:
    from mvgnn.models.estimators import build_estimator

    get = settings.get
    compile_networks = get("compile", False)
    if not isinstance(compile_networks, bool):
        raise ValueError(f"compile: {compile_networks!r} is not true or false")
    matcher, matcher_path = _matcher(get("matcher", "learned"), get("mmg_checkpoint"))
    threshold = get("threshold")
    if threshold == "auto":
        if validation_frames is None:
            raise ValueError("threshold: 'auto' needs validation frames of the rig")
        choose_threshold(matcher, validation_frames, matcher_path)
    elif threshold is not None:
        if isinstance(threshold, str) or not 0.0 <= float(threshold) <= 1.0:
            raise ValueError(f"threshold: {threshold!r} is not in [0, 1] (or auto / null)")
        matcher.hparams.threshold = float(threshold)
    refiner = _refiner(get("refiner", "crg"), get("refiner_checkpoint"), get("search"))
    spec = get("estimator", {"name": "triangulation"})
    if spec is not None and not isinstance(spec, (str, Mapping)):
        raise ValueError(f"estimator: {spec!r} is not a name or {{name: ..., ...}}")
    estimator = None if spec is None else build_estimator(_plain(spec))
    prg = None
    if get("prg_checkpoint"):
        if estimator is None:
            raise ValueError("prg_checkpoint: PRG refines initial poses; set an estimator")
        from mvgnn.models.prg import PRGModule

        prg = load_module(
            get("prg_checkpoint"), PRGModule, "prg_checkpoint", shipped_default="prg"
        ).eval()
        if get("person_threshold") is not None:
            value = get("person_threshold")
            if isinstance(value, str) or not 0.0 <= float(value) <= 1.0:
                raise ValueError(f"person_threshold: {value!r}, expected in [0, 1] (or null)")
            prg.hparams.person_threshold = float(value)
    pipeline = PosePipeline(matcher, estimator, refiner=refiner, prg=prg, torch_threads=threads)
    pipeline.to(pipeline_device(get("device")))
    if compile_networks and refiner is not None:
        refiner.compile_scorer()  # after the move: the compiled code is for that device
    return pipeline


def pipeline_device(value) -> torch.device:
    """The ``device`` setting as a ``torch.device`` (None: the CPU); a device this machine
    does not have is a ValueError naming the key."""
    if value is None:
        return torch.device("cpu")
    try:
        device = torch.device(str(value))
    except (RuntimeError, ValueError) as error:
        raise ValueError(f"device: {value!r} is not a torch device (cpu, cuda, cuda:N)") from error
    if device.type == "cuda":
        if not torch.cuda.is_available():
            raise ValueError(f"device: {value!r}, but this machine has no CUDA device")
        if device.index is not None and device.index >= torch.cuda.device_count():
            raise ValueError(
                f"device: {value!r}, but this machine has {torch.cuda.device_count()} CUDA "
                "device(s)"
            )
    elif device.type != "cpu":
        raise ValueError(f"device: {value!r} is not supported (cpu, cuda, cuda:N)")
    return device


def _matcher(name: str, checkpoint: str | None):
    """The matcher module and the checkpoint file it came from (None: a baseline)."""
    from mvgnn.models.mmg import MATCHERS, MMGModule

    if name not in MATCHERS:
        raise ValueError(f"matcher: {name!r} is not one of {MATCHERS}")
    path = None
    if name == "learned":
        if not checkpoint:
            raise ValueError("mmg_checkpoint: required with matcher=learned (or pick a baseline)")
        path = str(checkpoint_file(checkpoint, "mmg_checkpoint", shipped_default="mmg"))
        module = load_module(path, MMGModule, "mmg_checkpoint")
    else:
        module = MMGModule(matcher=name)
    return module.eval(), path


def _refiner(name: str, checkpoint: str | None, search: Mapping | None):
    from hydra.utils import get_class

    from mvgnn.models.search import SearchSettings

    if not checkpoint:
        return None
    if name not in REFINERS:
        raise ValueError(f"refiner: {name!r} is not one of {sorted(REFINERS)}")
    module = load_module(
        checkpoint, get_class(REFINERS[name]), "refiner_checkpoint", shipped_default=name
    ).eval()
    overrides = {k: v for k, v in (search or {}).items() if v is not None}
    # The checkpoint's settings with the chain's overrides, checked as a whole.
    merged = {**module.search_settings.to_dict(), **overrides}
    module.search_settings = SearchSettings.from_mapping(merged, "search")
    return module
