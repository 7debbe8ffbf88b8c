"""Where mvgnn finds the real data and its own shipped assets.

The real data (Shelf, Campus, Panoptic, CMU mocap; see ``shared/data/README.md``) is found
through one setting: the environment variable ``MVGNN_DATA``; a caller (a config key) may
pass an explicit root instead. Without either, it is ``../shared/data`` beside the
repository checkout.
"""

from __future__ import annotations

import os
from pathlib import Path

ENV_VAR = "MVGNN_DATA"
ASSETS = Path(__file__).resolve().parent / "assets"
_REPO_ROOT = Path(__file__).resolve().parent.parent


def data_root(override: str | os.PathLike | None = None) -> Path:
    """The real-data root: ``override`` if given, else ``$MVGNN_DATA``, else ``../shared/data``.

    The path is returned whether or not it exists; use :func:`require_data` to check.
    """
    if override not in (None, ""):
        return Path(override).expanduser()
    env = os.environ.get(ENV_VAR)
    if env:
        return Path(env).expanduser()
    return _REPO_ROOT.parent / "shared" / "data"


def require_data(
    relative: str | os.PathLike,
    root: str | os.PathLike | None = None,
    *,
    what: str = "data",
) -> Path:
    """The path of a data file: ``relative`` itself if it is absolute or exists from the
    working directory, else ``relative`` under the data root (:func:`data_root`).

    Raises FileNotFoundError naming ``what``, the path and the setting when it is absent.
    """
    candidate = Path(relative).expanduser()
    if candidate.is_absolute() or candidate.exists():
        path = candidate
    else:
        path = data_root(root) / candidate
    if not path.exists():
        raise FileNotFoundError(
            f"{what}: {path} not found (relative paths are read under the data root: the "
            f"'root' setting, else ${ENV_VAR}, else ../shared/data; see shared/data/README.md)"
        )
    return path
