"""``mvgnn-train``: train a module with Lightning, configured by Hydra (``conf/train.yaml``).

``train(cfg)`` is a plain function (tests call it with ``hydra.compose``); ``main`` is the
thin ``@hydra.main`` console script. Heavy imports stay inside the functions so the command
line answers quickly (``import lightning`` alone takes seconds).
"""

from __future__ import annotations

import logging

from omegaconf import DictConfig

log = logging.getLogger(__name__)

CONFIG_MODULE = "pkg://mvgnn.conf"


def _instantiate_group(group: DictConfig | None) -> list:
    """Instantiate every ``_target_`` entry of a callbacks/logger group (a mapping)."""
    from hydra.utils import instantiate

    if not group:
        return []
    return [instantiate(c) for c in group.values() if c is not None and "_target_" in c]


def train(cfg: DictConfig) -> dict[str, float]:
    """Fit ``cfg.model`` on ``cfg.data`` with ``cfg.trainer``; optionally test.

    Returns the trainer's final metrics (``callback_metrics`` after fit, then test's) as
    plain floats.
    """
    import lightning as L
    import torch
    from hydra.utils import instantiate

    if cfg.get("torch_threads") is not None:
        torch.set_num_threads(int(cfg.torch_threads))
    if cfg.get("seed") is not None:
        L.seed_everything(int(cfg.seed), workers=True)
    datamodule = instantiate(cfg.data)
    model = instantiate(cfg.model)
    trainer = instantiate(
        cfg.trainer,
        callbacks=_instantiate_group(cfg.get("callbacks")),
        logger=_instantiate_group(cfg.get("logger")) or False,
    )
    metrics: dict[str, float] = {}
    if cfg.get("train", True):
        trainer.fit(model, datamodule=datamodule, ckpt_path=cfg.get("ckpt_path"))
        metrics.update({k: float(v) for k, v in trainer.callback_metrics.items()})
        checkpoint = getattr(trainer, "checkpoint_callback", None)
        if checkpoint is not None and checkpoint.best_model_path:
            log.info("best checkpoint: %s", checkpoint.best_model_path)
    if cfg.get("test", False):
        ckpt = "best" if cfg.get("train", True) and trainer.checkpoint_callback else None
        trainer.test(model, datamodule=datamodule, ckpt_path=ckpt)
        metrics.update({k: float(v) for k, v in trainer.callback_metrics.items()})
    return metrics


def main() -> None:
    import hydra

    @hydra.main(version_base="1.3", config_path=CONFIG_MODULE, config_name="train")
    def _run(cfg: DictConfig) -> float | None:
        metrics = train(cfg)
        # A sweeper (e.g. Optuna) reads the returned value; report the validation loss.
        return metrics.get("val/loss")

    _run()


if __name__ == "__main__":
    main()
