"""Shared test fixtures: the real-data root, skipping with a clear reason where it is absent."""

from __future__ import annotations

import pytest

from mvgnn.paths import ENV_VAR, data_root


@pytest.fixture(scope="session")
def data_dir():
    """The real-data root (``$MVGNN_DATA`` or ``../shared/data``); skips the test if absent."""
    root = data_root()
    if not (root / "README.md").exists():
        pytest.skip(f"real data not found at {root} (set {ENV_VAR}); CI has it")
    return root
