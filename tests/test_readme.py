"""Every command of the README, as a user types it, from a folder outside the repository.

Each line of the README's ``bash`` blocks (and its Python block) runs in a fresh folder that
holds the files the commands name (``my_rig.yaml``, ``openpose_json/``, ``detections.json``,
``mmpose/``, ``RUN/checkpoints.yaml``, ``MY_MMG.ckpt``, ...: small synthetic Shelf-rig scenes
and the shipped modules), with this environment's console scripts on ``PATH``. A figure the
README promises beside a command (``PCP3D 97.9``) must come out of that command's own output.

Two kinds of lines are not run to their end, each listed below with its reason: the quick
start's install steps (``.ci/run`` runs the second line itself, from a clean clone; the test
runs the first line's ``mvgnn-demo``), and the commands that take longer than CI's budget or
need a machine this one is not (multi-hour sweeps, full training runs, Slurm): those run with
Hydra's ``--cfg all`` (a sweep at its first job), which composes the whole configuration
with every override checked and prints it, so a key or a group option the README gets wrong
still fails.
"""

from __future__ import annotations

import json
import os
import re
import shlex
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from mvgnn.cli import split_comment

pytestmark = pytest.mark.slow

ROOT = Path(__file__).resolve().parents[1]
README = ROOT / "README.md"
SCRIPTS = Path(sys.executable).parent

#: Lines composed (:func:`composed_form`), not run: the reason each takes too long here.
COMPOSED_ONLY = {
    "mvgnn-train model=mmg": "a full training run (about 10 minutes)",
    "mvgnn-train model=crg data=synthetic_campus trainer.max_epochs=5": "5 epochs of CRG",
    "mvgnn-train -m model=mmg model.balanced_bce=false,true": "two full training runs",
    "mvgnn-train model=volumetric": "a full training run",
    "mvgnn-train model=prg": "a full training run",
    "mvgnn-train model=prg model.initial_estimator.name=volumetric "
    "+model.initial_estimator.checkpoint=VOL.ckpt": "a full training run",
    "mvgnn-train model=crg hydra.run.dir=RUN ckpt_path=RUN/checkpoints/last.ckpt":
        "resumes a full training run",
    "mvgnn-eval -m experiment=table3": "12 evaluations",
    "mvgnn-eval -m experiment=table4": "12 evaluations",
    "mvgnn-eval -m experiment=views_sweep pipeline=mmg_crg": "a sweep over view subsets",
    "mvgnn-eval -m experiment=crg_search_sweep pipeline=mmg_crg": "a sweep of CRG searches",
    "mvgnn-eval -m experiment=table3 hydra/launcher=local_parallel": "12 evaluations",
    "mvgnn-train -m hydra/launcher=slurm trainer=gpu model=mmg,crg,prg "
    "hydra.launcher.partition=gpu": "a Slurm cluster with GPUs",
}  # fmt: skip
#: The quick start's lines: the install is .ci/run's; what runs after it is the job.
QUICK_START = {
    "python3 -m venv .venv && . .venv/bin/activate && pip install -e . && mvgnn-demo":
        "mvgnn-demo",
    'python3 -m venv .venv && . .venv/bin/activate && pip install -e ".[dev]" && python -m pytest':
        None,  # .ci/run: this very test run
}  # fmt: skip


def readme_commands() -> list[str]:
    """The README's shell lines, comments removed, in order."""
    lines = []
    for block in re.findall(r"```bash\n(.*?)```", README.read_text(), re.S):
        for line in block.splitlines():
            command = _without_comment(line).strip()
            if command:
                lines.append(command)
    return lines


def _without_comment(line: str) -> str:
    """``line`` up to a ``#`` that starts a shell comment (outside quotes)."""
    return split_comment(line)[0]


def promised(line: str) -> float | None:
    """The PCP3D a README line's comment promises (``... PCP3D 97.9`` or ``...: 97.5``)."""
    comment = line.split("#", 1)[1] if "#" in line else ""
    found = re.search(r"(?:PCP3D|:) (\d+\.\d)\s*$", comment)
    return float(found.group(1)) if found else None


def composed_form(command: str) -> str:
    """``command`` as a composition that runs nothing: Hydra's ``--cfg all`` (the job's and
    Hydra's own config, the launcher's keys included). Hydra takes ``--cfg`` without ``-m``
    only, so a sweep is composed at its first job (each swept value's first)."""
    words = shlex.split(command)
    if "-m" in words:
        words.remove("-m")
        words = [w.split(",")[0] if "=" in w else w for w in words]
    return shlex.join([*words, "--cfg", "all"])


def shell(command: str, cwd: Path, timeout: int = 1800) -> subprocess.CompletedProcess:
    env = os.environ | {"PATH": f"{SCRIPTS}{os.pathsep}{os.environ['PATH']}",
                        "MVGNN_CACHE": str(cwd.parent / "cache")}  # fmt: skip
    return subprocess.run(["bash", "-c", command], cwd=cwd, env=env, capture_output=True,
                          text=True, timeout=timeout)  # fmt: skip


@pytest.fixture(scope="module")
def user_files(tmp_path_factory) -> Path:
    """A folder outside the repository with every file the README's commands name."""
    import yaml

    from mvgnn.assets import checkpoint_path, rig_path
    from mvgnn.data.datamodules import SyntheticDataModule
    from mvgnn.data.readers import (
        DetectionFrame,
        load_shipped_rig,
        write_detections,
        write_openpose_folder,
        write_rig_yaml,
    )
    from mvgnn.data.user_frames import frames_to_detections
    from mvgnn.skeletons import get_mapping
    from tests._people import canonical_as_body25

    folder = tmp_path_factory.mktemp("user") / "work"
    folder.mkdir()
    assert ROOT not in folder.parents
    rig = load_shipped_rig("shelf")
    write_rig_yaml(rig, folder / "my_rig.yaml")
    shutil.copy(rig_path("shelf"), folder / "calibration_shelf.json")  # VoxelPose: no sizes
    scenes = SyntheticDataModule("shelf", test_size=6).dataset("test")
    detections = frames_to_detections([scenes.frame(i) for i in range(6)])
    write_detections(folder / "detections.json", detections)
    frames = [
        DetectionFrame(f, {v: canonical_as_body25(p) for v, p in zip(detections.views, people)})
        for f, people in enumerate(detections.frames)
    ]  # fmt: skip
    write_openpose_folder(folder / "openpose_json", frames, detections.views, prefix="cam")
    (folder / "mmpose").mkdir()
    to_coco = get_mapping("canonical15_to_coco17")
    for v, view in enumerate(detections.views):
        video = []
        for f, people in enumerate(detections.frames):
            coco = np.asarray(to_coco(people[v][..., :2]))
            scores = np.nan_to_num(np.asarray(to_coco(people[v][..., 2:3].repeat(2, -1)))[..., 0])
            video.append({"frame_id": f, "instances": [
                {"keypoints": np.nan_to_num(k).tolist(), "keypoint_scores": s.tolist()}
                for k, s in zip(coco, scores)]})  # fmt: skip
        (folder / "mmpose" / f"{view}.json").write_text(json.dumps(video))
    for name, shipped in (("MY_MMG", "mmg_long"), ("MY_CRG", "crg_fused_seeds"),
                          ("MY_PRG", "prg"), ("VOL", "volumetric")):  # fmt: skip
        shutil.copy(checkpoint_path(shipped), folder / f"{name}.ckpt")
    (folder / "RUN").mkdir()
    listed = {"mmg": "../MY_MMG.ckpt", "crg_fused_seeds": "../MY_CRG.ckpt",
              "prg": "../MY_PRG.ckpt"}  # fmt: skip
    (folder / "RUN" / "checkpoints.yaml").write_text(yaml.safe_dump(listed))
    return folder


def test_the_readme_lines_are_all_known_here():
    """A README line this test does not know would go unrun: every line is run or listed."""
    commands = readme_commands()
    assert len(commands) >= 20
    for key in (*COMPOSED_ONLY, *QUICK_START):
        assert key in commands, f"listed here but not in the README: {key}"


def _readme_lines() -> list[str]:
    """The README's shell lines with their comments (for the promised figures)."""
    lines = []
    for block in re.findall(r"```bash\n(.*?)```", README.read_text(), re.S):
        lines += [line for line in block.splitlines() if line.strip()]
    return lines


#: Lines that read the real data (``$MVGNN_DATA``): skipped with the reason where it is absent.
NEEDS_DATA = ("data=shelf", "data=synthetic_panoptic", "experiment=table3", "experiment=table4",
              "experiment=views_sweep", "experiment=crg_search_sweep")  # fmt: skip


@pytest.mark.parametrize("line", _readme_lines(), ids=lambda line: _without_comment(line)[:70])
def test_a_readme_command_runs_as_written(line, user_files, tmp_path, request):
    command = _without_comment(line).strip()
    if any(part in command for part in NEEDS_DATA):
        request.getfixturevalue("data_dir")  # skips, naming $MVGNN_DATA, where it is absent
    if command in QUICK_START:
        if QUICK_START[command] is None:
            pytest.skip(".ci/run runs this line itself, from a clean clone")
        command = QUICK_START[command]
    work = tmp_path / "work"
    shutil.copytree(user_files, work, symlinks=True)
    composed = command in COMPOSED_ONLY
    done = shell(composed_form(command) if composed else command, work)
    assert done.returncode == 0, f"{command}\n{done.stdout[-4000:]}\n{done.stderr[-4000:]}"
    if composed or "--help" in command:
        return
    figure = promised(line)
    if figure is not None:
        metrics = json.loads(next(work.glob("outputs/eval/*/*/metrics.json")).read_text())
        assert round(metrics["metrics"]["pcp/average"], 1) == figure, (command, metrics)
    if command.startswith("mvgnn-infer"):
        from mvgnn.io import read_poses

        (poses,) = work.glob("outputs/infer/*/*/poses.json")
        found = read_poses(poses)
        assert found.version == 2 and len(found.frames) == 6
        assert sum(len(f.poses) for f in found.frames) > 0
        skeleton = re.search(r"output_skeleton=(\w+)", command)
        assert found.skeleton == (skeleton.group(1) if skeleton else "canonical15")


def test_the_readme_python_runs_as_written(user_files, tmp_path):
    (code,) = re.findall(r"```python\n(import mvgnn\n.*?)```", README.read_text(), re.S)
    work = tmp_path / "work"
    shutil.copytree(user_files, work, symlinks=True)
    (work / "example.py").write_text(code)
    done = shell(f"{sys.executable} example.py", work)
    assert done.returncode == 0, done.stderr[-4000:]
    assert done.stdout.count("torch.Size([") == 6
