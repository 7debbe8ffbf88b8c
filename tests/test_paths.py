"""The one data setting: an explicit root, else $MVGNN_DATA, else ../shared/data."""

from __future__ import annotations

import pytest

from mvgnn.paths import ENV_VAR, data_root, require_data


def test_data_root_precedence(monkeypatch, tmp_path):
    monkeypatch.setenv(ENV_VAR, str(tmp_path / "env"))
    assert data_root() == tmp_path / "env"
    assert data_root(tmp_path / "explicit") == tmp_path / "explicit"
    monkeypatch.delenv(ENV_VAR)
    assert data_root().parts[-2:] == ("shared", "data")


def test_require_data_resolves_under_the_root_and_names_what_is_missing(monkeypatch, tmp_path):
    (tmp_path / "shelf").mkdir()
    monkeypatch.chdir(tmp_path / "shelf")  # a relative path that does not exist from here
    assert require_data("shelf", tmp_path) == tmp_path / "shelf"
    absolute = tmp_path / "shelf"
    assert require_data(absolute, "/nowhere") == absolute
    with pytest.raises(FileNotFoundError, match=f"calibration: .*campus not found.*{ENV_VAR}"):
        require_data("campus", tmp_path, what="calibration")
