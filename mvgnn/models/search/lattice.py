"""The lattices CRG queries and the pruning of what it finds (paper section 3.3.1).

:func:`ball_lattice` (the paper's balls), :func:`cube_lattice` (the official code's cube),
:func:`search_levels` (the coarse-to-fine schedule of radii and steps), the counts of those
that budgets check without building them (:func:`ball_lattice_size`,
:func:`search_level_count`) and :func:`nms_3d`. All lengths in mm.
"""

from __future__ import annotations

import math

import numpy as np
import torch
from torch import Tensor

from mvgnn.geometry import BudgetError, check_budget

__all__ = [
    "MAX_SEARCH_LEVELS",
    "ball_lattice",
    "ball_lattice_size",
    "cube_lattice",
    "nms_3d",
    "search_level_count",
    "search_levels",
]

# Lattice points exactly on a ball's surface (e.g. (0, 0, tau) with r = tau) are inside:
# tolerance relative to the step, far below any lattice spacing.
_REL_TOL = 1e-6
#: The most levels a coarse-to-fine search may have (the paper's has 2; 32 levels of the
#: paper's factor 0.25 take a 200 mm step below 1e-16 mm, far under float precision).
MAX_SEARCH_LEVELS = 32
# Bytes per point of the cube ball_lattice builds before keeping the ball (the float64
# grid, the meshgrid's axes, the squared norms).
_CUBE_POINT_BYTES = 56
# Above this many points per axis (a ratio radius / step of 60) the ball's size is the
# volume estimate 4/3 pi (r / step)^3 (then over any query budget) instead of a count.
_EXACT_COUNT_AXIS = 60


def ball_lattice_size(radius: float, step: float) -> float:
    """How many points :func:`ball_lattice` ``(radius, step)`` returns, without building it:
    exact up to a ratio ``radius / step`` of 60 (a ball of ~900,000 points), the volume
    ``4/3 pi (radius / step)^3`` beyond (``inf`` for an infinite ratio)."""
    if not (step > 0 and radius >= 0):
        raise ValueError(
            f"ball_lattice_size: need step > 0 and radius >= 0 (mm), got {step}, {radius}"
        )
    ratio = radius / step
    if not math.isfinite(ratio):
        return math.inf
    if ratio > _EXACT_COUNT_AXIS:
        return 4.0 / 3.0 * math.pi * ratio**3
    n = math.floor(ratio + _REL_TOL)
    axis = np.arange(-n, n + 1, dtype=np.float64)
    plane = axis[:, None] ** 2 + axis[None, :] ** 2  # x^2 + y^2 of each column of the cube
    room = ratio**2 * (1 + _REL_TOL) + _REL_TOL - plane
    column = np.where(room >= 0, 2 * np.floor(np.sqrt(np.maximum(room, 0))) + 1, 0)
    return float(column.sum())


def search_level_count(tau0: float, step_factor: float, eps: float) -> float:
    """How many levels :func:`search_levels` makes from the step ``tau0`` shrunk by
    ``step_factor`` down to ``eps`` (mm), without making them."""
    if not (tau0 > 0 and eps > 0 and 0 < step_factor < 1):
        raise ValueError(
            f"search_level_count: need tau0, eps > 0 and 0 < step_factor < 1, got {tau0}, "
            f"{eps}, {step_factor}"
        )
    if eps * (1 - _REL_TOL) > tau0:
        return 1.0
    return 1.0 + math.floor(
        math.log(eps * (1 - _REL_TOL) / tau0) / math.log(step_factor) + _REL_TOL
    )


def ball_lattice(
    radius: float, step: float, *, dtype: torch.dtype = torch.float32, device=None
) -> Tensor:
    """The points of the cubic lattice of ``step`` (mm) through the origin inside the ball of
    ``radius`` (mm, surface included): offsets ``[L, 3]``, the origin first.

    The origin is always a lattice point, so a refinement level re-scores the current best and
    the best score of a proposal never decreases from one level to the next.
    """
    if not (step > 0 and radius >= 0):
        raise ValueError(f"ball_lattice: need step > 0 and radius >= 0 (mm), got {step}, {radius}")
    ratio = radius / step
    side = 2 * ratio + 1
    check_budget(
        side**3 * _CUBE_POINT_BYTES if math.isfinite(side) else math.inf,
        f"ball_lattice: a ball of radius {radius:g} mm at step {step:g} mm (a cube of "
        f"~{side**3:.3g} lattice points)",
        "raise the step or lower the radius",
    )
    n = math.floor(ratio + _REL_TOL)
    axis = torch.arange(-n, n + 1, dtype=torch.float64)
    grid = torch.stack(torch.meshgrid(axis, axis, axis, indexing="ij"), dim=-1).reshape(-1, 3)
    norm2 = (grid * grid).sum(-1)
    inside = norm2 <= (radius / step) ** 2 * (1 + _REL_TOL) + _REL_TOL
    points = grid[inside]
    # Nearest first (the origin leads), ties in lattice order: stable and deterministic.
    order = torch.sort(norm2[inside], stable=True).indices
    return (points[order] * step).to(dtype=dtype, device=device)


def cube_lattice(
    half_width: float = 200.0,
    points_per_axis: int = 8,
    *,
    dtype: torch.dtype = torch.float32,
    device=None,
) -> Tensor:
    """The official code's lattice: ``points_per_axis^3`` offsets ``[L, 3]`` (mm) evenly
    spaced over ``[-half_width, half_width]`` on each axis (both ends included; with an even
    count the origin is not a lattice point)."""
    if points_per_axis < 1 or half_width < 0:
        raise ValueError(
            f"cube_lattice: need points_per_axis >= 1 and half_width >= 0, got "
            f"{points_per_axis}, {half_width}"
        )
    if points_per_axis == 1:
        axis = torch.zeros(1, dtype=torch.float64)
    else:
        axis = torch.linspace(-half_width, half_width, points_per_axis, dtype=torch.float64)
    grid = torch.stack(torch.meshgrid(axis, axis, axis, indexing="ij"), dim=-1)
    return grid.reshape(-1, 3).to(dtype=dtype, device=device)


def search_levels(
    r0: float = 300.0,
    tau0: float = 200.0,
    radius_factor: float = 0.6,
    step_factor: float = 0.25,
    eps: float = 50.0,
) -> list[tuple[float, float]]:
    """The ``(radius, step)`` (mm) of each level: ``r_{t+1} = gamma r_t``,
    ``tau_{t+1} = gamma' tau_t`` from ``(r0, tau0)`` while ``tau_t >= eps`` (the level whose
    step reaches ``eps`` is the last). The paper's values give ``[(300, 200), (180, 50)]``.
    """
    if not (0 < radius_factor <= 1 and 0 < step_factor < 1):
        raise ValueError(
            f"search_levels: need 0 < radius_factor <= 1 and 0 < step_factor < 1, got "
            f"{radius_factor}, {step_factor}"
        )
    if not (tau0 > 0 and eps > 0 and r0 >= 0):
        raise ValueError(f"search_levels: need tau0 > 0, eps > 0, r0 >= 0, got {tau0}, {eps}, {r0}")
    count = search_level_count(tau0, step_factor, eps)
    if count > MAX_SEARCH_LEVELS:
        raise BudgetError(
            f"search_levels: eps {eps:g} mm from tau0 {tau0:g} mm at step_factor "
            f"{step_factor:g} makes {count:.3g} levels, over the limit of {MAX_SEARCH_LEVELS}"
        )
    levels = [(float(r0), float(tau0))]
    radius, step = float(r0), float(tau0)
    while step * step_factor >= eps * (1 - _REL_TOL):
        radius, step = radius * radius_factor, step * step_factor
        levels.append((radius, step))
    return levels


def nms_3d(centres: Tensor, scores: Tensor, distance: float) -> Tensor:
    """Greedy 3D non-maximum suppression: indices ``[K]`` of the kept centres, best first.

    A centre is dropped when a better-scored kept one lies within ``distance`` (mm). Ties in
    score keep the earlier index.
    """
    if centres.dim() != 2 or centres.shape[-1] != 3 or scores.shape != centres.shape[:1]:
        raise ValueError(
            f"nms_3d: expected centres [M, 3] and scores [M], got {tuple(centres.shape)} and "
            f"{tuple(scores.shape)}"
        )
    order = torch.sort(scores, descending=True, stable=True).indices
    if order.numel() == 0:
        return order
    ordered = centres[order].detach().double()
    close = (torch.cdist(ordered, ordered) <= distance).cpu().numpy()
    # M is the number of proposals and seeds (tens per frame): the greedy pass is a short loop,
    # over numpy rows, where a torch op per step would cost its dispatch overhead M times.
    alive = np.ones(order.numel(), dtype=bool)
    kept = []
    for i in range(order.numel()):
        if alive[i]:
            kept.append(i)
            alive &= ~close[i]  # the later ones near i; the earlier ones are decided already
    return order[torch.as_tensor(kept, dtype=torch.long, device=order.device)]
