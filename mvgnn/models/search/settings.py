"""The settings of CRG's search, in one place: :class:`SearchSettings`.

One typed dataclass serves the model config (``model.search`` of ``conf/model/crg*.yaml``,
through the Hydra ConfigStore node ``search/settings`` that :func:`register_configs` stores),
the chain's overrides (``search`` of ``conf/pipeline_defaults.yaml``: the same keys, each
null for "the checkpoint's") and the code (:meth:`SearchSettings.run`, the search a trained
scorer runs). Its checks name the key that cannot work (:func:`check_search_settings`) and
refuse a search too large to run (:func:`check_search_size`).

This module imports neither torch nor the searches until a search runs: the configuration
tree registers it at import (``mvgnn.conf``), and console scripts read their configs before
they load torch.
"""

from __future__ import annotations

import math
import numbers
from collections.abc import Mapping
from dataclasses import asdict, dataclass, field, fields
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from torch import Tensor

    from mvgnn.models.search.searches import Scorer, SearchResult

__all__ = [
    "MAX_QUERIES_PER_PROPOSAL",
    "MEAN_CANDIDATE_FRACTION",
    "RAY_LENGTH_MM",
    "SEARCH_DEFAULTS",
    "SEARCH_MODES",
    "SEED_RAYS",
    "SearchSettings",
    "check_search_settings",
    "check_search_size",
    "register_configs",
]

SEARCH_MODES = ("paper", "official")
#: Whose rays pair into seeds: the 2D centre candidates the matcher left unmatched, or all.
SEED_RAYS = ("unmatched", "all")
#: With ``mean_radius > 0`` the search hands over its centres down to this fraction of the
#: score threshold: the best of the weighted mean's ball scores higher than a coarse level's
#: best query (on validation scenes the same accuracy as handing over every centre, for
#: fewer queries).
MEAN_CANDIDATE_FRACTION = 0.5
#: A search that would score more 3D points than this per proposal (all its levels, or its
#: cube, or the weighted mean's ball) is refused: the paper's search scores 198 per
#: proposal, the official cube 512, the realtime chain's 19 + 81; 100,000 is seconds a
#: person a frame on a CPU.
MAX_QUERIES_PER_PROPOSAL = 100_000
#: The longest capture space (mm) a ray of the official search crosses, for its budget: the
#: diagonal of the largest human-scale box (100 m, :data:`mvgnn.geometry.sanity.MAX_SPACE_MM`).
RAY_LENGTH_MM = 100_000.0


def _setting(default, help: str):
    return field(default=default, metadata={"help": help})


@dataclass
class SearchSettings:
    """How CRG searches for person centres around the coarse ones (lengths in mm).

    ``mode`` ``"paper"``: the coarse-to-fine balls of
    :func:`~mvgnn.models.search.coarse_to_fine_search`; ``"official"``: the official code's
    one cubic lattice plus queries along the unmatched rays
    (:func:`~mvgnn.models.search.cube_search`). The field's ``help`` metadata is what the
    configs document.
    """

    mode: str = _setting("paper", "paper (coarse-to-fine balls) | official (one cubic lattice)")
    r0: float = _setting(300.0, "mm, initial ball radius")
    tau0: float = _setting(200.0, "mm, initial lattice step")
    radius_factor: float = _setting(0.6, "gamma: the ball's radius shrinks by it per level")
    step_factor: float = _setting(0.25, "gamma': the lattice step shrinks by it per level")
    eps: float = _setting(50.0, "mm, stop once the step has reached it")
    cube_half_width: float = _setting(200.0, "official: the cube spans +-this (mm) on each axis")
    cube_points: int = _setting(8, "official: points per axis")
    ray_step: float = _setting(200.0, "official: spacing (mm) of the queries along unmatched rays")
    nms_distance: float = _setting(300.0, "mm between refined centres of one person")
    score_threshold: float = _setting(0.5, "a centre is kept at this confidence")
    pair_seed_gap: float = _setting(
        0.0,
        "mm; > 0: also seed where two candidates' rays pass this close (0: off; not in the paper)",
    )
    pair_seed_threshold: float = _setting(0.3, "a seed becomes a proposal at this confidence")
    pair_seed_rays: str = _setting(
        "unmatched", "unmatched: the candidates the matcher left alone | all"
    )
    pair_seed_refine: bool = _setting(
        True, "false: the seeds kept skip the search levels (one scorer call fewer)"
    )
    mean_radius: float = _setting(
        0.0,
        "mm; > 0: each centre moves to the confidence-weighted mean of a ball of this "
        "radius around it (not in the paper)",
    )
    mean_step: float = _setting(100.0, "mm, that ball's lattice step")
    mean_power: float = _setting(3.0, "weights confidence ** power")

    @classmethod
    def from_mapping(cls, values: Mapping | None, where: str = "model.search") -> SearchSettings:
        """Settings from ``values`` (missing keys default), checked
        (:func:`check_search_settings`); ``ValueError`` naming ``where.<key>`` otherwise."""
        values = dict(values or {})
        unknown = set(values) - set(SEARCH_DEFAULTS)
        if unknown:
            raise ValueError(
                f"unknown {where} keys {sorted(unknown)}; known: {sorted(SEARCH_DEFAULTS)}"
            )
        merged = {**SEARCH_DEFAULTS, **values}
        check_search_settings(merged, where)
        return cls(**merged)

    def to_dict(self) -> dict:
        return asdict(self)

    def run(
        self,
        scorer: Scorer,
        proposals: Tensor,
        *,
        space_center,
        space_size,
        ray_origin: Tensor | None = None,
        ray_direction: Tensor | None = None,
        all_rays: tuple[Tensor, Tensor] | None = None,
        score_threshold: float | None = None,
    ) -> SearchResult:
        """Refined centres from coarse ``proposals [P, 3]`` (mm) by this search, ``scorer``
        judging the points (``points [Q, 3] -> [Q]`` in [0, 1]).

        ``ray_origin``, ``ray_direction`` (``[R, 3]``): the rays of the 2D candidates the
        matcher left unmatched; they seed the official search, and the paper's with
        ``pair_seed_gap > 0`` (where two nearly meet:
        :func:`~mvgnn.models.search.ray_pair_seeds`), or ``all_rays`` (every candidate's)
        with ``pair_seed_rays: all``. With ``mean_radius > 0`` the centres found down to
        :data:`MEAN_CANDIDATE_FRACTION` of the threshold then move to the weighted mean of a
        ball around them (:func:`~mvgnn.models.search.weighted_mean_refinement`), which
        applies the threshold. ``score_threshold``: instead of this one's.
        """
        from mvgnn.models.search.searches import (
            coarse_to_fine_search,
            cube_search,
            ray_pair_seeds,
            weighted_mean_refinement,
        )

        s = self
        threshold = s.score_threshold if score_threshold is None else score_threshold
        final_threshold = threshold
        if s.mean_radius > 0:  # the weighted mean's ball may lift a centre over it
            threshold = threshold * MEAN_CANDIDATE_FRACTION
        if s.mode == "paper":
            seeds = None
            if s.pair_seed_gap > 0 and s.pair_seed_rays == "all" and all_rays is not None:
                ray_origin, ray_direction = all_rays
            if s.pair_seed_gap > 0 and ray_origin is not None and ray_direction is not None:
                seeds = ray_pair_seeds(
                    ray_origin.to(proposals),
                    ray_direction.to(proposals),
                    space_center,
                    space_size,
                    s.pair_seed_gap,
                )
            found = coarse_to_fine_search(
                scorer,
                proposals,
                r0=s.r0,
                tau0=s.tau0,
                radius_factor=s.radius_factor,
                step_factor=s.step_factor,
                eps=s.eps,
                nms_distance=s.nms_distance,
                score_threshold=threshold,
                seeds=seeds,
                seed_threshold=s.pair_seed_threshold,
                refine_seeds=s.pair_seed_refine,
            )
        else:
            found = cube_search(
                scorer,
                proposals,
                half_width=s.cube_half_width,
                points_per_axis=s.cube_points,
                ray_origins=ray_origin,
                ray_directions=ray_direction,
                space_center=space_center,
                space_size=space_size,
                ray_step=s.ray_step,
                nms_distance=s.nms_distance,
                score_threshold=threshold,
            )
        if s.mean_radius > 0:
            found = weighted_mean_refinement(
                scorer,
                found,
                s.mean_radius,
                s.mean_step,
                s.mean_power,
                nms_distance=s.nms_distance,
                score_threshold=final_threshold,
            )
        return found


#: The defaults of every setting, by key (``SearchSettings()`` as a plain dict).
SEARCH_DEFAULTS: dict = asdict(SearchSettings())
_NON_NUMERIC_KEYS = tuple(f.name for f in fields(SearchSettings) if f.type in ("str", "bool"))


def check_search_settings(settings: Mapping, where: str = "model.search") -> None:
    """Raise ``ValueError`` naming ``where.<key>`` for a search setting that cannot work.

    ``settings`` holds every key of :data:`SEARCH_DEFAULTS`. Lengths in mm: ``tau0``,
    ``eps``, ``ray_step`` > 0, ``eps <= tau0`` (else the search stops before its first
    refinement), ``r0``, ``cube_half_width``, ``nms_distance`` >= 0; ``0 < radius_factor <=
    1``, ``0 < step_factor < 1`` (the lattice must shrink), ``cube_points`` a whole number
    >= 1, ``score_threshold`` and ``pair_seed_threshold`` in [0, 1] (confidences),
    ``pair_seed_gap`` >= 0 mm (0: no seeds), ``pair_seed_rays`` one of :data:`SEED_RAYS`,
    ``pair_seed_refine`` a bool,
    ``mean_radius`` >= 0 mm (0: no :func:`~mvgnn.models.search.weighted_mean_refinement`),
    ``mean_step`` > 0 mm and ``mean_power`` > 0; every number finite. Then the search's size
    (:func:`check_search_size`): at most :data:`MAX_QUERIES_PER_PROPOSAL` queries per
    proposal, a :class:`~mvgnn.geometry.sanity.BudgetError` (a ``ValueError``) otherwise.
    """
    s = settings
    if s["mode"] not in SEARCH_MODES:
        raise ValueError(f"{where}.mode: {s['mode']!r} is not one of {SEARCH_MODES}")
    if s["pair_seed_rays"] not in SEED_RAYS:
        raise ValueError(
            f"{where}.pair_seed_rays: {s['pair_seed_rays']!r} is not one of {SEED_RAYS}"
        )
    if not isinstance(s["pair_seed_refine"], bool):
        raise ValueError(
            f"{where}.pair_seed_refine: {s['pair_seed_refine']!r} is not true or false"
        )
    for key in (k for k in SEARCH_DEFAULTS if k not in _NON_NUMERIC_KEYS):
        value = s[key]
        if isinstance(value, bool) or not isinstance(value, numbers.Real) or math.isnan(value):
            raise ValueError(f"{where}.{key}: {value!r} is not a number")
        if not math.isfinite(value):
            raise ValueError(f"{where}.{key}: {value!r} is not a finite number")
    rules = [
        ("tau0", s["tau0"] > 0, "> 0 mm"),
        ("eps", s["eps"] > 0, "> 0 mm"),
        ("ray_step", s["ray_step"] > 0, "> 0 mm"),
        ("r0", s["r0"] >= 0, ">= 0 mm"),
        ("cube_half_width", s["cube_half_width"] >= 0, ">= 0 mm"),
        ("nms_distance", s["nms_distance"] >= 0, ">= 0 mm"),
        ("radius_factor", 0 < s["radius_factor"] <= 1, "in (0, 1]"),
        ("step_factor", 0 < s["step_factor"] < 1, "in (0, 1)"),
        (
            "cube_points",
            s["cube_points"] >= 1 and s["cube_points"] == int(s["cube_points"]),
            "a whole number >= 1",
        ),
        ("score_threshold", 0 <= s["score_threshold"] <= 1, "in [0, 1] (a confidence)"),
        ("pair_seed_gap", s["pair_seed_gap"] >= 0, ">= 0 mm (0: no seeds)"),
        ("pair_seed_threshold", 0 <= s["pair_seed_threshold"] <= 1, "in [0, 1] (a confidence)"),
        ("mean_radius", s["mean_radius"] >= 0, ">= 0 mm (0: no weighted mean)"),
        ("mean_step", s["mean_step"] > 0, "> 0 mm"),
        ("mean_power", s["mean_power"] > 0, "> 0"),
    ]
    for key, ok, expected in rules:
        if not ok:
            raise ValueError(f"{where}.{key}: {s[key]:g}, expected {expected}")
    if s["eps"] > s["tau0"]:
        raise ValueError(
            f"{where}.eps: {s['eps']} mm is larger than {where}.tau0 ({s['tau0']} mm): the "
            "search would stop before its first refinement; expected eps <= tau0"
        )
    check_search_size(s, where)


def check_search_size(settings: Mapping, where: str = "model.search") -> None:
    """Raise :class:`~mvgnn.geometry.sanity.BudgetError` naming ``where.<key>`` and the number
    when the search of ``settings`` (ranges already checked) would score more than
    :data:`MAX_QUERIES_PER_PROPOSAL` points per proposal, or make more than
    :data:`~mvgnn.models.search.MAX_SEARCH_LEVELS` levels. Counted, never built: the paper's
    levels (:func:`~mvgnn.models.search.ball_lattice_size` of each), the official cube and
    the points of a ray through a 100 m box, the weighted mean's ball."""
    from mvgnn.geometry.sanity import BudgetError
    from mvgnn.models.search.lattice import (
        MAX_SEARCH_LEVELS,
        ball_lattice_size,
        search_level_count,
        search_levels,
    )

    s, budget = settings, MAX_QUERIES_PER_PROPOSAL
    over = f"over the budget of {budget:,} queries per proposal"
    if s["mode"] == "paper":
        count = search_level_count(s["tau0"], s["step_factor"], s["eps"])
        if count > MAX_SEARCH_LEVELS:
            raise BudgetError(
                f"{where}.eps: {s['eps']:g} mm from tau0 {s['tau0']:g} mm at step_factor "
                f"{s['step_factor']:g} makes {count:.3g} levels, over the limit of "
                f"{MAX_SEARCH_LEVELS}"
            )
        levels = search_levels(s["r0"], s["tau0"], s["radius_factor"], s["step_factor"], s["eps"])
        sizes = [ball_lattice_size(radius, step) for radius, step in levels]
        total = sum(sizes)
        if sizes[0] > budget:  # the first ball alone: r0 against tau0
            raise BudgetError(
                f"{where}.r0: {s['r0']:g} mm at {where}.tau0 {s['tau0']:g} mm makes a first "
                f"level of ~{sizes[0]:.3g} queries per proposal (~{total:.3g} over "
                f"{len(levels)} level{'s' if len(levels) > 1 else ''}), {over}"
            )
        if total > budget:  # the later levels: the balls shrink slower than the steps
            worst = max(range(len(sizes)), key=sizes.__getitem__)
            radius, step = levels[worst]
            raise BudgetError(
                f"{where}.eps: {s['eps']:g} mm makes {len(levels)} levels and ~{total:.3g} "
                f"queries per proposal, {over} (level {worst + 1}: a ball of radius "
                f"{radius:.4g} mm at step {step:.4g} mm, ~{sizes[worst]:.3g} points; r0 "
                f"{s['r0']:g} mm, tau0 {s['tau0']:g} mm, radius_factor {s['radius_factor']:g}, "
                f"step_factor {s['step_factor']:g})"
            )
    else:
        cube = float(s["cube_points"]) ** 3
        if cube > budget:
            raise BudgetError(
                f"{where}.cube_points: {s['cube_points']:g} makes {s['cube_points']:g}^3 = "
                f"{cube:.3g} queries per proposal, {over}"
            )
        along = RAY_LENGTH_MM / s["ray_step"]
        if along > budget:
            raise BudgetError(
                f"{where}.ray_step: {s['ray_step']:g} mm puts up to ~{along:.3g} queries on each "
                f"ray through a {RAY_LENGTH_MM / 1000:g} m capture space, {over}"
            )
    if s["mean_radius"] > 0:
        ball = ball_lattice_size(s["mean_radius"], s["mean_step"])
        if ball > budget:
            raise BudgetError(
                f"{where}.mean_radius: {s['mean_radius']:g} mm at mean_step {s['mean_step']:g} mm "
                f"makes a ball of ~{ball:.3g} queries per centre, {over}"
            )


def register_configs() -> None:
    """Store :class:`SearchSettings` in Hydra's ConfigStore as ``search/settings``, the
    schema and defaults that ``conf/model/crg.yaml`` takes into ``model.search`` (its
    defaults list: ``/search/settings@search``). Called by ``mvgnn.conf`` at import, so any
    compose of the tree finds it; storing twice is harmless."""
    from hydra.core.config_store import ConfigStore

    ConfigStore.instance().store(group="search", name="settings", node=SearchSettings)
