"""Shared test fixtures: the real-data root, skipping with a clear reason where it is absent."""

from __future__ import annotations

import pytest
import torch

from mvgnn.paths import ENV_VAR, data_root

# The tests run small graphs, where a second intra-op thread costs more than it brings, and
# on a 2-core machine two threads per process oversubscribe the cores under any other load.
torch.set_num_threads(1)


@pytest.fixture(scope="session")
def data_dir():
    """The real-data root (``$MVGNN_DATA`` or ``../shared/data``); skips the test if absent."""
    root = data_root()
    if not (root / "README.md").exists():
        pytest.skip(f"real data not found at {root} (set {ENV_VAR}); CI has it")
    return root


@pytest.fixture(autouse=True)
def _threshold_cache(tmp_path_factory, monkeypatch):
    """The chosen-threshold cache (mvgnn.pipeline.threshold_cache_dir) in a folder of the
    test session's own: tests neither read a user's cache nor write into it."""
    monkeypatch.setenv("MVGNN_CACHE", str(tmp_path_factory.getbasetemp() / "mvgnn_cache"))
