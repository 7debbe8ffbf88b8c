"""Turn a training checkpoint into a shipped one: weights and hyperparameters only.

The optimiser state, loops and callbacks are dropped (they triple the size and are of no use
for inference); ``--estimator-checkpoint`` rewrites a PRG's ``initial_estimator.checkpoint``
(a path on the training machine) to another value, e.g. ``shipped`` for the packaged
volumetric module.

    python experiments/ship_checkpoint.py RUN/checkpoints/last.ckpt mmg
    python experiments/ship_checkpoint.py PRG_V.ckpt prg_volumetric --estimator-checkpoint shipped

Writes ``mvgnn/assets/checkpoints/<name>.ckpt``; ``name`` must be one of
``mvgnn.assets.SHIPPED_CHECKPOINTS``.
"""

from __future__ import annotations

import argparse

import torch

from mvgnn.assets import SHIPPED_CHECKPOINTS, checkpoint_path

# mvgnn_module: the class the checkpoint holds (mvgnn.checkpoints tells it from there first).
KEEP = ("state_dict", "hyper_parameters", "hparams_name", "pytorch-lightning_version", "epoch",
        "global_step", "mvgnn_module")  # fmt: skip


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("checkpoint")
    parser.add_argument("name", choices=sorted(SHIPPED_CHECKPOINTS))
    parser.add_argument("--estimator-checkpoint", default=None)
    args = parser.parse_args()
    # Our own training output: weights_only reads it whole (its loop and callback states too).
    source = torch.load(args.checkpoint, map_location="cpu", weights_only=True)
    shipped = {k: source[k] for k in KEEP if k in source}
    if args.estimator_checkpoint is not None:
        estimator = shipped["hyper_parameters"].get("initial_estimator")
        if not isinstance(estimator, dict) or "checkpoint" not in estimator:
            raise SystemExit(
                f"{args.checkpoint}: hyper_parameters has no initial_estimator.checkpoint"
            )
        estimator["checkpoint"] = args.estimator_checkpoint
    target = checkpoint_path(args.name)
    torch.save(shipped, target)
    print(f"{target}: {target.stat().st_size / 1e6:.2f} MB")


if __name__ == "__main__":
    main()
