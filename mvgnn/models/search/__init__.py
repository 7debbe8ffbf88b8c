"""Where CRG looks (paper section 3.3.1), in three rooms:

* :mod:`~mvgnn.models.search.lattice`: the query lattices (balls, the official cube), the
  coarse-to-fine schedule, their sizes counted for budgets, 3D NMS;
* :mod:`~mvgnn.models.search.searches`: the searches a scorer runs (the paper's
  coarse-to-fine search, seeds from pairs of rays, the official cube search, the weighted
  mean refinement);
* :mod:`~mvgnn.models.search.settings`: :class:`SearchSettings`, the one typed record of
  their settings that the configs, the chain and the modules share.

Every public name is importable from here. The names load on first use: the configuration
tree imports :mod:`~mvgnn.models.search.settings` before torch is needed.
"""

from __future__ import annotations

import importlib

_ROOMS = {
    "lattice": (
        "MAX_SEARCH_LEVELS",
        "ball_lattice",
        "ball_lattice_size",
        "cube_lattice",
        "nms_3d",
        "search_level_count",
        "search_levels",
    ),
    "searches": (
        "Scorer",
        "SearchResult",
        "coarse_to_fine_search",
        "cube_search",
        "ray_pair_seeds",
        "ray_points",
        "weighted_mean_refinement",
    ),
    "settings": (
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
    ),
}
_ROOM_OF = {name: room for room, names in _ROOMS.items() for name in names}

__all__ = sorted(_ROOM_OF)


def __getattr__(name: str):
    room = _ROOM_OF.get(name)
    if room is None:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    value = getattr(importlib.import_module(f"{__name__}.{room}"), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(__all__))
