"""The red-team matrix of bad inputs (``experiments/red_team.py``) as a test: every case, run
as a user types it in a fresh folder, is refused in one line naming the key or the file, or
runs to a right output (with the warning it deserves). Nothing runs a checkpoint's code,
crashes, hangs, or shows a traceback."""

from __future__ import annotations

import shutil
import sys
from pathlib import Path

import pytest

pytestmark = pytest.mark.slow

EXPERIMENTS = Path(__file__).resolve().parents[1] / "experiments"
sys.path.insert(0, str(EXPERIMENTS))
import red_team  # noqa: E402  (an experiment script, importable from its folder)


@pytest.fixture(scope="module")
def base(tmp_path_factory):
    folder = tmp_path_factory.mktemp("red_team") / "base"
    folder.mkdir()
    return folder, red_team.base_files(folder)


@pytest.mark.parametrize("case", red_team.CASES, ids=lambda case: case.name[:60])
def test_a_bad_input_is_refused_in_one_line_or_runs_right(case, base, tmp_path, monkeypatch):
    folder, files = base
    here = tmp_path / "case"
    shutil.copytree(folder, here)
    monkeypatch.setenv("MVGNN_CACHE", str(tmp_path / "cache"))
    here_files = {k: here / Path(v).name for k, v in files.items()}
    outcome, last = red_team.run_case(case, here, here_files, None)
    assert outcome in ("refused, one line, named", "ran", "ran, with a warning"), (outcome, last)
    if case.group == "crash" and outcome.startswith("ran"):
        assert "warning" in outcome, (case.name, last)  # an absurd rig never passes unsaid
