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


def require_data(relative: str | os.PathLike, root: str | os.PathLike | None = None) -> Path:
    """``relative`` under the data root; FileNotFoundError naming the setting if it is absent."""
    path = data_root(root) / relative
    if not path.exists():
        raise FileNotFoundError(
            f"{path} not found: set {ENV_VAR} to the folder that holds the real data "
            f"(see shared/data/README.md), or pass the data root explicitly"
        )
    return path
