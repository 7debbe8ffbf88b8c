"""Gather an ``mvgnn-eval -m`` sweep into one markdown table: ``mvgnn-collect-sweep``
(:mod:`mvgnn.sweeps`), kept at this path for the commands that name it.

    python experiments/collect_sweep.py multirun/eval/<date>/<time> --out experiments/results/X.md
"""

from __future__ import annotations

from mvgnn.sweeps import collect, main

__all__ = ["collect", "main"]

if __name__ == "__main__":
    main(prog="collect_sweep.py")
