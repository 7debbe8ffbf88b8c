"""Training curves (:func:`plot_training_curves`): the metrics of a Lightning ``CSVLogger`` run
against the training step, one subplot per family of metrics (``train/loss`` and ``val/loss``
together)."""

from __future__ import annotations

import csv
import math
import os
from collections.abc import Sequence
from pathlib import Path

from mvgnn.viz import common

__all__ = ["plot_training_curves"]

# Metric-name prefixes that name the stage a metric was logged in, and the suffixes Lightning
# appends when a metric is logged both per step and per epoch: a family is what remains.
_STAGES = ("train", "val", "test", "predict")
_LIGHTNING_SUFFIXES = ("_step", "_epoch")


def _metrics_file(metrics_csv, func: str) -> Path:
    if not isinstance(metrics_csv, (str, os.PathLike)):
        raise ValueError(f"{func}: metrics_csv must be a path, got {type(metrics_csv).__name__}")
    source = Path(metrics_csv)
    if source.is_dir():
        found = [p for p in source.glob("**/metrics.csv") if p.is_file()]
        if not found:
            raise ValueError(f"{func}: metrics_csv folder {str(source)!r} holds no metrics.csv")
        return max(found, key=lambda p: (p.stat().st_mtime, str(p)))
    if not source.is_file():
        raise ValueError(f"{func}: metrics_csv {str(source)!r} is not a file or a folder")
    return source


def _read_metrics(source: Path, keys, func: str) -> dict[str, tuple[list[float], list[float]]]:
    """``{column: (steps, values)}`` of the non-empty, finite cells of each requested column."""
    with open(source, newline="") as handle:
        reader = csv.DictReader(handle)
        columns = list(reader.fieldnames or [])
        if "step" not in columns:
            raise ValueError(
                f"{func}: metrics_csv {str(source)!r} has no 'step' column (columns: {columns}); "
                "expected a Lightning CSVLogger metrics.csv"
            )
        if keys is None:
            wanted = [c for c in columns if c not in ("epoch", "step")]
        else:
            wanted = [keys] if isinstance(keys, str) else [str(k) for k in keys]
            missing = [k for k in wanted if k not in columns]
            if missing:
                raise ValueError(
                    f"{func}: keys {missing} are not columns of metrics_csv {str(source)!r} "
                    f"(columns: {columns})"
                )
        series = {key: ([], []) for key in wanted}
        for line, row in enumerate(reader, start=2):
            step_cell = (row.get("step") or "").strip()
            if not step_cell:
                continue
            try:
                step = float(step_cell)
                cells = {key: (row.get(key) or "").strip() for key in wanted}
                numbers = {key: float(cell) for key, cell in cells.items() if cell}
            except ValueError:
                raise ValueError(
                    f"{func}: metrics_csv {str(source)!r} line {line} has a non-numeric cell"
                ) from None
            for key, value in numbers.items():
                if math.isfinite(value):
                    series[key][0].append(step)
                    series[key][1].append(value)
    if keys is None:
        series = {key: values for key, values in series.items() if values[0]}
    if not series:
        raise ValueError(f"{func}: metrics_csv {str(source)!r} has no metric values to plot")
    return series


def _family(column: str) -> str:
    """``train/loss``, ``val/loss`` and ``train/loss_epoch`` -> ``loss``: one subplot each."""
    stage, _, rest = column.partition("/")
    name = rest if rest and stage in _STAGES else column
    for stage in _STAGES:
        if not rest and name.startswith(f"{stage}_"):
            name = name[len(stage) + 1 :]
    for suffix in _LIGHTNING_SUFFIXES:
        if name.endswith(suffix) and len(name) > len(suffix):
            name = name[: -len(suffix)]
    return name


def plot_training_curves(
    path, metrics_csv, keys: Sequence[str] | None = None, *, title: str | None = None
) -> Path:
    """The metrics of a Lightning ``CSVLogger`` run against the training step, as PNG.

    Args:
        path: the PNG file (parent folders are made).
        metrics_csv: a ``metrics.csv`` (columns ``epoch``, ``step`` and one per metric; empty
            cells where a metric was not logged at that step), or a folder: the newest
            ``**/metrics.csv`` under it.
        keys: the columns to plot (default every column but ``epoch`` and ``step`` that holds
            a value). Columns of one family (``train/loss``, ``val/loss``) share a subplot.
        title: the figure title (default the CSV's path).

    Returns:
        ``path`` as a :class:`~pathlib.Path`. Raises ValueError for a missing file, a CSV
        without a ``step`` column or without a requested key, before anything is written.
    """
    func = "plot_training_curves"
    target = common.png_target(path, func)
    source = _metrics_file(metrics_csv, func)
    series = _read_metrics(source, keys, func)
    families: dict[str, list[str]] = {}
    for column in series:
        families.setdefault(_family(column), []).append(column)

    from matplotlib.figure import Figure

    columns = min(len(families), 2)
    rows = math.ceil(len(families) / columns)
    figure = Figure(figsize=(6.0 * columns, 3.2 * rows + 0.5), layout="constrained")
    panels = list(figure.subplots(rows, columns, squeeze=False).ravel())
    for ax, (family, members) in zip(panels, families.items(), strict=False):
        positive = True
        for column in members:
            steps, values = series[column]
            positive = positive and bool(values) and min(values) > 0
            # Sparse series (validation: one value an epoch) read better as dots on a line.
            marker = "o" if len(values) <= 50 else None
            ax.plot(steps, values, marker=marker, markersize=3, linewidth=1.2, label=column)
            if not values:
                ax.text(
                    0.5,
                    0.5,
                    f"{column}: no values logged",
                    transform=ax.transAxes,
                    ha="center",
                    va="center",
                    fontsize=8,
                )
        values = [v for column in members for v in series[column][1]]
        if positive and values and max(values) / min(values) > 100:
            ax.set_yscale("log")
        ax.set_title(family, fontsize=10)
        ax.set_xlabel("step")
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=8)
    for ax in panels[len(families) :]:
        ax.set_axis_off()
    figure.suptitle(title if title is not None else str(source), fontsize=10)
    return common.save_png(figure, target)
