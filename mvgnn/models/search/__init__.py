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

#: The rooms, in the order a name is looked for: the settings first, which load no torch.
_ROOMS = ("settings", "lattice", "searches")


def _room_of(name: str):
    for room in _ROOMS:
        module = importlib.import_module(f"{__name__}.{room}")
        if name in module.__all__:
            return module
    return None


def __getattr__(name: str):
    module = _room_of(name) if not name.startswith("_") else None
    if module is None:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    value = getattr(module, name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    names = (importlib.import_module(f"{__name__}.{room}").__all__ for room in _ROOMS)
    return sorted(set(globals()).union(*names))
