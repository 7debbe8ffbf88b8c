"""Moved to :mod:`mvgnn.viz`. This shim stays only while ``mvgnn/train.py`` (not this change's
to edit) imports ``from mvgnn.plots import plot_training_curves``; remove it once that line
reads ``from mvgnn.viz import plot_training_curves``."""

from mvgnn.viz import plot_training_curves

__all__ = ["plot_training_curves"]
