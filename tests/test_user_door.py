"""The user's door gives the evaluator's accuracy: the real Shelf OpenPose detections written
as OpenPose ``--write_json`` folders (people by OpenPose's greedy PAF rule), through
``mvgnn-infer`` with bare defaults, scored as ``mvgnn-eval data=shelf`` scores itself.

Both commands run as a user types them, in a folder outside the repository. With
``--part_candidates`` (every candidate, as the evaluator reads them) the door equals the
evaluator; without, it equals the evaluator given the same information
(``data.ungrouped=false``: the candidates no person took left out).
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from mvgnn.io import read_poses

pytestmark = pytest.mark.slow

SCRIPTS = Path(sys.executable).parent


def shell(command: str, cwd: Path, data_dir: Path) -> str:
    """``command`` run by bash in ``cwd`` with this environment's scripts first on PATH."""
    env = os.environ | {"PATH": f"{SCRIPTS}{os.pathsep}{os.environ['PATH']}",
                        "MVGNN_DATA": str(data_dir), "MVGNN_CACHE": str(cwd / "cache")}  # fmt: skip
    done = subprocess.run(["bash", "-c", command], cwd=cwd, env=env, capture_output=True,
                          text=True, timeout=1200)  # fmt: skip
    assert done.returncode == 0, f"{command}\n{done.stdout[-3000:]}\n{done.stderr[-3000:]}"
    return done.stdout + done.stderr


def door_pcp(poses_file: Path, data_dir: Path):
    """Shelf PCP3D of a poses file in shelf14, frames by their numbers 300..600."""
    from mvgnn.data.readers import read_skeletons
    from mvgnn.metrics import shelf_pcp3d

    poses = read_poses(poses_file)
    assert poses.skeleton == "shelf14" and poses.mapping == "canonical15_to_shelf14_4da"
    truth = read_skeletons(data_dir / "shelf" / "4d_association" / "gt.txt")
    by_number = {f.frame: f.poses for f in poses.frames}
    assert sorted(by_number) == list(range(300, 300 + len(truth)))
    return shelf_pcp3d(
        [by_number[300 + k] for k in range(len(truth))],
        [{a: p[:14] for a, p in frame.items()} for frame in truth],
    )


@pytest.fixture(scope="module")
def shelf_openpose(data_dir, tmp_path_factory):
    """The Shelf detections as OpenPose folders: people only, and with --part_candidates."""
    from mvgnn.data.paf_parse import openpose_frames
    from mvgnn.data.readers import read_4dassoc_detection_views, read_rig, write_openpose_folder

    folder = data_dir / "shelf" / "4d_association"
    rig = read_rig(folder / "calibration.json")
    views = read_4dassoc_detection_views(folder / "detection", rig)
    numbers = range(300, 300 + len(views[0]))
    out = tmp_path_factory.mktemp("user")
    for name, candidates in (("openpose", False), ("openpose_candidates", True)):
        frames = openpose_frames(views, numbers, rig.names, part_candidates=candidates)
        write_openpose_folder(out / name, frames, rig.names, prefix="shelf")
    return out, folder / "calibration.json"


def evaluator(data_dir: Path, cwd: Path, *overrides: str) -> dict:
    # Both tests evaluate into one folder: the second replaces the first's outputs.
    command = "mvgnn-eval data=shelf progress=false hydra.run.dir=eval overwrite=true"
    shell(" ".join([command, *overrides]), cwd, data_dir)
    report = json.loads((cwd / "eval" / "metrics.json").read_text())
    return report["metrics"]


def test_openpose_json_with_part_candidates_equals_the_evaluator(shelf_openpose, data_dir):
    cwd, calibration = shelf_openpose
    shell(f"mvgnn-infer rig={calibration} detections=openpose_candidates/ "
          "output_skeleton=shelf14 hydra.run.dir=door", cwd, data_dir)  # fmt: skip
    door = door_pcp(cwd / "door" / "poses.json", data_dir)
    metrics = evaluator(data_dir, cwd)
    assert metrics["pcp/average"] >= 97.7
    assert abs(door.average - metrics["pcp/average"]) <= 0.2
    for actor in (0, 1, 2):
        assert door.per_actor[actor] >= 96.0, door
        assert door.per_actor[actor] == pytest.approx(metrics[f"pcp/actor {actor}"], abs=0.5)
    chain = read_poses(cwd / "door" / "poses.json").chain
    assert chain["pipeline"] == "default" and chain["settings"]["compile"] is True
    assert chain["presets"][:2] == ["default", "realtime_seeded"]


def test_openpose_json_of_people_only_equals_the_evaluator_on_the_same_information(
    shelf_openpose, data_dir
):
    cwd, calibration = shelf_openpose
    shell(f"mvgnn-infer rig={calibration} detections=openpose/ output_skeleton=shelf14 "
          "hydra.run.dir=people", cwd, data_dir)  # fmt: skip
    door = door_pcp(cwd / "people" / "poses.json", data_dir)
    metrics = evaluator(data_dir, cwd, "data.ungrouped=false")
    assert abs(door.average - metrics["pcp/average"]) <= 0.2
    assert door.average >= 97.0  # 97.5 measured: experiments/results/user_door.md
    frames = read_poses(cwd / "people" / "poses.json").frames
    assert all(np.isfinite(f.poses).all() for f in frames)
