"""``mvgnn-train``: train a module with Lightning, configured by Hydra (``conf/train.yaml``).

``train(cfg)`` is a plain function (tests call it with ``hydra.compose``); ``main`` is the
thin ``@hydra.main`` console script. Heavy imports stay inside the functions so the command
line answers quickly (``import lightning`` alone takes seconds).
"""

from __future__ import annotations

import logging
from collections.abc import Mapping

from omegaconf import DictConfig

log = logging.getLogger(__name__)

CONFIG_MODULE = "pkg://mvgnn.conf"


# Lightning warns of two things mvgnn does on purpose (pyproject's pytest filters say why):
# an IterableDataset with an exact __len__, and on_before_batch_transfer overridden (a module
# given plain lists of frames builds their graphs there; the data modules yield them ready).
_BY_DESIGN = (
    "Your `IterableDataset` has `__len__` defined",
    "You have overridden `on_before_batch_transfer`",
)

_RESUMING_INTO_OWN_DIRECTORY = r"Checkpoint directory .* exists and is not empty"


def _instantiate_group(group: DictConfig | None) -> list:
    """Instantiate every ``_target_`` entry of a callbacks/logger group (a mapping)."""
    from hydra.utils import instantiate

    if not group:
        return []
    return [instantiate(c) for c in group.values() if c is not None and "_target_" in c]


def train(cfg: DictConfig, overrides: list[str] | None = None) -> dict[str, float]:
    """Fit ``cfg.model`` on ``cfg.data`` with ``cfg.trainer``; optionally test.

    With ``cfg.stages`` (a list of model configs, e.g. ``[mmg, crg, prg]``) each is trained
    instead, in turn or ``cfg.stage_jobs`` at once (:func:`train_stages`), with the run's
    command-line ``overrides`` (default: Hydra's record of them) applied to every stage.

    The run is recorded (:func:`run_record`) with its module's hyperparameters: the composed
    config (``cfg``, Hydra's node left out) and ``overrides`` go to every logger's
    hyperparameters (``hparams.yaml``: ``config``, ``overrides``) and into every checkpoint
    (``checkpoint["run"]``), so a run says which command-line values made it.

    Returns the trainer's final metrics (``callback_metrics`` after fit, then test's) as
    plain floats; with stages, each prefixed by its stage (``mmg/val/loss``, ...).
    """
    if cfg.get("stages"):
        if overrides is None:
            overrides = _run_overrides(cfg)
        stage_overrides = cfg.get("stage_overrides") or {}
        unknown = set(stage_overrides) - set(cfg.stages)
        if unknown:
            raise ValueError(
                f"stage_overrides: {sorted(unknown)} are not in stages {list(cfg.stages)}"
            )
        _, metrics = train_stages(
            list(cfg.stages),
            overrides,
            cfg.paths.output_dir,
            {k: list(v) for k, v in stage_overrides.items()},
            int(cfg.get("stage_jobs") or 1),
        )
        return metrics
    import warnings

    import lightning as L
    import torch
    from hydra.utils import instantiate

    resume = _checked_inputs(cfg)
    for message in _BY_DESIGN:
        warnings.filterwarnings("ignore", message=message)
    if resume:
        # Resuming writes into the interrupted run's checkpoint directory on purpose: there
        # ModelCheckpoint also gets back its best-k record (another directory loses it).
        warnings.filterwarnings("ignore", message=_RESUMING_INTO_OWN_DIRECTORY)

    if cfg.get("torch_threads") is not None:
        torch.set_num_threads(int(cfg.torch_threads))
    if cfg.get("seed") is not None:
        L.seed_everything(int(cfg.seed), workers=True)
    record = run_record(cfg, _run_overrides(cfg) if overrides is None else overrides)
    datamodule = instantiate(cfg.data)
    model = instantiate(cfg.model)
    trainer = instantiate(
        cfg.trainer,
        callbacks=[*_instantiate_group(cfg.get("callbacks")), _record_callback(record)],
        logger=_instantiate_group(cfg.get("logger")) or False,
    )
    for logger in trainer.loggers:
        logger.log_hyperparams(record)
    metrics: dict[str, float] = {}
    if cfg.get("train", True):
        # weights_only=True given, not left to torch's default (an environment variable,
        # TORCH_FORCE_NO_WEIGHTS_ONLY_LOAD, turns that off): Lightning's own load is safe too.
        trainer.fit(model, datamodule=datamodule, ckpt_path=resume, weights_only=True)
        metrics.update({k: float(v) for k, v in trainer.callback_metrics.items()})
        checkpoint = getattr(trainer, "checkpoint_callback", None)
        if checkpoint is not None and checkpoint.best_model_path and trainer.is_global_zero:
            log.info("best checkpoint: %s", checkpoint.best_model_path)
        if cfg.get("curves", True) and trainer.is_global_zero:
            _draw_curves(trainer, cfg.paths.output_dir)
    if cfg.get("test", False):
        ckpt = "best" if cfg.get("train", True) and trainer.checkpoint_callback else None
        trainer.test(model, datamodule=datamodule, ckpt_path=ckpt, weights_only=True)
        metrics.update({k: float(v) for k, v in trainer.callback_metrics.items()})
    return metrics


def _checked_inputs(cfg: DictConfig) -> str | None:
    """The checkpoints a run reads, checked before anything is built
    (:mod:`mvgnn.checkpoints`: a local file, no URL, loadable with ``weights_only=True``):
    ``ckpt_path`` (returned, as the absolute path Lightning resumes from; None: no resume)
    must hold a training state of the model's class; ``model.initial_estimator.checkpoint``
    (a PRG's volumetric estimator, loaded on its first use) must be a local file."""
    from hydra.utils import get_class

    from mvgnn.checkpoints import checkpoint_file, resume_checkpoint

    model = cfg.get("model") or {}
    estimator = model.get("initial_estimator")
    if isinstance(estimator, Mapping) and estimator.get("checkpoint"):
        key = "model.initial_estimator.checkpoint"
        checkpoint_file(estimator["checkpoint"], key, shipped_default="volumetric")
    if not cfg.get("ckpt_path"):
        return None
    target = model.get("_target_")
    return resume_checkpoint(cfg.ckpt_path, get_class(target) if target else None, "ckpt_path")


def _draw_curves(trainer, output_dir: str) -> None:
    """``<output_dir>/training_curves.png`` from the run's CSV log, if it kept one."""
    from pathlib import Path

    from lightning.pytorch.loggers import CSVLogger

    from mvgnn.viz import plot_training_curves

    for logger in trainer.loggers:
        metrics = Path(logger.log_dir) / "metrics.csv" if isinstance(logger, CSVLogger) else None
        if metrics is not None and metrics.exists():
            path = plot_training_curves(Path(output_dir) / "training_curves.png", metrics)
            log.info("training curves: %s", path)
            return


def _run_overrides(cfg: DictConfig) -> list[str]:
    """The command-line overrides of this run (Hydra's record of them; none outside Hydra)."""
    if "hydra" in cfg:
        return list(cfg.hydra.overrides.task)
    from hydra.core.hydra_config import HydraConfig

    if not HydraConfig.initialized():
        return []
    return list(HydraConfig.get().overrides.task)


def run_record(cfg: DictConfig, overrides: list[str]) -> dict:
    """What a run records beside its module's hyperparameters: ``config``, the composed
    config as plain values (interpolations resolved where they can be, Hydra's node left
    out), and ``overrides``, the command-line overrides that composed it."""
    from omegaconf import OmegaConf

    raw = OmegaConf.to_container(cfg, resolve=False)
    config = {}
    for key in cfg:
        if key == "hydra":
            continue
        try:
            value = cfg[key]
            config[key] = (
                OmegaConf.to_container(value, resolve=True) if OmegaConf.is_config(value) else value
            )
        except Exception:  # an interpolation only another process can resolve: as written
            config[key] = raw[key]
    return {"config": config, "overrides": [str(o) for o in overrides]}


def _record_callback(record: dict):
    """A callback writing ``record`` into every checkpoint, as ``checkpoint["run"]``."""
    import lightning as L

    class RunRecord(L.Callback):
        def on_save_checkpoint(self, trainer, pl_module, checkpoint: dict) -> None:
            checkpoint["run"] = record

    return RunRecord()


def train_stages(
    stages: list[str],
    overrides: list[str],
    output_dir: str,
    stage_overrides: dict[str, list[str]] | None = None,
    jobs: int = 1,
) -> tuple[dict[str, str], dict[str, float]]:
    """Train the model configs ``stages`` (e.g. MMG, CRG and PRG: their training is
    independent, each on its own synthetic scenes), one after the other or ``jobs`` at once.

    Each stage composes ``conf/train.yaml`` with ``model=<stage>``, its
    ``stage_overrides``, then ``overrides`` (the data, trainer, ... for every stage; they
    win over a stage's own), and writes into
    ``<output_dir>/<stage>/`` (checkpoints, logs). Needs an initialised Hydra (inside a
    ``@hydra.main`` app or an ``initialize_config_module`` block).

    With ``jobs > 1`` the stages train in that many worker processes (each with the run's
    ``torch_threads``), started in the order listed as workers come free: on 2 cores put
    the longest stage where it starts at once. A worker's console output (progress bars,
    Lightning's messages) goes to ``<output_dir>/<stage>/console.log``, not the terminal.

    Returns the best (else last) checkpoint of each stage, also written to
    ``<output_dir>/checkpoints.yaml``, and the stages' final metrics prefixed by stage.
    """
    from pathlib import Path

    import yaml

    if jobs < 1:
        raise ValueError(f"stage_jobs: {jobs}; expected >= 1 (stages trained at once)")
    lists = {s: _stage_overrides(s, overrides, output_dir, stage_overrides) for s in stages}
    configs = compose_stages(stages, overrides, output_dir, stage_overrides)
    for stage, cfg in configs.items():
        log.info("stage %s: training %s into %s", stage, cfg.model._target_, cfg.paths.output_dir)
    if jobs == 1:
        results = {stage: train(cfg, lists[stage]) for stage, cfg in configs.items()}
    else:
        results = _train_in_workers(configs, jobs, lists)
    checkpoints, metrics = {}, {}
    for stage, cfg in configs.items():
        metrics |= {f"{stage}/{k}": v for k, v in results[stage].items()}
        found = sorted((Path(cfg.paths.output_dir) / "checkpoints").glob("*.ckpt"))
        best = next((p for p in found if p.name != "last.ckpt"), None) or (found or [None])[0]
        checkpoints[stage] = None if best is None else str(best)
    Path(output_dir).mkdir(parents=True, exist_ok=True)
    (Path(output_dir) / "checkpoints.yaml").write_text(yaml.safe_dump(checkpoints))
    return checkpoints, metrics


def compose_stages(
    stages: list[str],
    overrides: list[str],
    output_dir: str,
    stage_overrides: dict[str, list[str]] | None = None,
) -> dict[str, DictConfig]:
    """The training config of each stage of :func:`train_stages` (same arguments)."""
    from hydra import compose

    return {
        stage: compose(
            config_name="train",
            overrides=_stage_overrides(stage, overrides, output_dir, stage_overrides),
        )
        for stage in stages
    }


def _stage_overrides(
    stage: str,
    overrides: list[str],
    output_dir: str,
    stage_overrides: dict[str, list[str]] | None = None,
) -> list[str]:
    """The overrides that compose the training config of ``stage`` (:func:`compose_stages`)."""
    from pathlib import Path

    kept = [o for o in overrides if o.split("=", 1)[0].lstrip("+~") not in STAGE_KEYS]
    # The run's own overrides come last: they win over a stage's defaults.
    return [
        f"model={stage}",
        *(stage_overrides or {}).get(stage, []),
        *kept,
        "stages=null",
        f"paths.output_dir={Path(output_dir) / stage}",
    ]


def _train_in_workers(
    configs: dict[str, DictConfig], jobs: int, overrides: dict[str, list[str]]
) -> dict[str, dict]:
    """:func:`train` of each config (with its ``overrides``) in a pool of ``jobs`` fresh
    (spawned) processes."""
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor

    from omegaconf import OmegaConf

    # Spawned, not forked: a forked child inherits torch's thread pools and Lightning's
    # state from this process. The configs travel as YAML, interpolations unresolved.
    context = multiprocessing.get_context("spawn")
    with ProcessPoolExecutor(max_workers=jobs, mp_context=context) as pool:
        futures = {
            stage: pool.submit(_train_logged, OmegaConf.to_yaml(cfg), overrides[stage])
            for stage, cfg in configs.items()
        }
        results = {}
        for stage, future in futures.items():
            try:
                results[stage] = future.result()
            except Exception as err:
                pool.shutdown(wait=False, cancel_futures=True)  # the stages not started yet
                raise RuntimeError(
                    f"stage {stage} failed ({type(err).__name__}: {err}); its console output: "
                    f"{configs[stage].paths.output_dir}/console.log"
                ) from err
            log.info("stage %s: done", stage)
    return results


def _train_logged(config_yaml: str, overrides: list[str]) -> dict[str, float]:
    """A worker's :func:`train`, its stdout and stderr (file descriptors included, where
    Lightning's progress bars write) sent to ``<output_dir>/console.log``."""
    import os
    import sys
    from pathlib import Path

    from omegaconf import OmegaConf

    cfg = OmegaConf.create(config_yaml)
    out = Path(cfg.paths.output_dir)
    out.mkdir(parents=True, exist_ok=True)
    with open(out / "console.log", "w") as console:
        sys.stdout.flush()
        sys.stderr.flush()
        os.dup2(console.fileno(), 1)
        os.dup2(console.fileno(), 2)
        logging.basicConfig(level=logging.INFO, stream=sys.stderr, force=True)
        try:
            return train(cfg, overrides)
        except Exception:
            log.exception("stage failed")  # the traceback, where the message points
            raise


#: Keys of a multi-stage run that its stages do not inherit.
STAGE_KEYS = ("stages", "stage_overrides", "stage_jobs", "model", "paths.output_dir")


def main() -> None:
    from mvgnn.cli import run_app

    def _run(cfg: DictConfig) -> float | None:
        metrics = train(cfg)
        # A sweeper (e.g. Optuna) reads the returned value; report the validation loss.
        return metrics.get("val/loss")

    run_app("train", _run)


if __name__ == "__main__":
    main()
