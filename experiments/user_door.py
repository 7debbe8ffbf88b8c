"""The user's door against the evaluator on the real Shelf detections.

The 301 frames' BODY_25 candidates (4D-Association's files) are assembled into people by
OpenPose's greedy PAF rule and written as OpenPose ``--write_json`` folders, three ways: the
BODY_25 people alone (what OpenPose writes by default), the same with ``--part_candidates``
(every candidate, also those no person took: what the evaluator reads), and the people reduced
to COCO-17 (what a COCO-17 detector gives: no neck, no mid-hip). Each goes through
``mvgnn-infer`` with bare defaults and ``output_skeleton=shelf14``, run as a user types it in a
folder outside the repository; the poses file is scored with the evaluator's scorer beside
``mvgnn-eval data=shelf`` (all candidates) and ``mvgnn-eval data=shelf data.ungrouped=false``
(the people's candidates only). The per-frame time of ``mvgnn-infer`` (median after the
warm-up) is compared with ``mvgnn-bench`` on the same chain, run in the same call.

    python experiments/user_door.py

Writes experiments/results/user_door.md.
"""

from __future__ import annotations

import json
import os
import re
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

RESULTS = Path(__file__).resolve().parent / "results"
SCRIPTS = Path(sys.executable).parent


def shell(command: str, cwd: Path) -> str:
    env = os.environ | {"PATH": f"{SCRIPTS}{os.pathsep}{os.environ['PATH']}"}
    done = subprocess.run(["bash", "-c", command], cwd=cwd, env=env, capture_output=True,
                          text=True)  # fmt: skip
    if done.returncode != 0:
        raise SystemExit(f"{command} failed:\n{done.stdout[-3000:]}\n{done.stderr[-3000:]}")
    return done.stdout + done.stderr


def write_folders(out: Path) -> Path:
    from mvgnn.data.paf_parse import openpose_frames
    from mvgnn.data.readers import (
        DetectionFrame,
        read_4dassoc_detection_views,
        read_rig,
        write_openpose_folder,
    )
    from mvgnn.paths import data_root
    from mvgnn.skeletons import get_mapping

    folder = data_root() / "shelf" / "4d_association"
    rig = read_rig(folder / "calibration.json")
    views = read_4dassoc_detection_views(folder / "detection", rig)
    numbers = range(300, 300 + len(views[0]))
    for name, candidates in (("body25", False), ("body25_candidates", True)):
        frames = openpose_frames(views, numbers, rig.names, part_candidates=candidates)
        write_openpose_folder(out / name, frames, rig.names, prefix="shelf")
    to_coco = get_mapping("body25_to_coco17")
    coco = (
        DetectionFrame(f.number, {v: to_coco(p) for v, p in f.people.items()})
        for f in openpose_frames(views, numbers, rig.names)
    )
    write_openpose_folder(out / "coco17", coco, rig.names, prefix="shelf")
    return folder / "calibration.json"


def door_scores(poses_file: Path) -> dict:
    """PCP3D (the evaluator's scorer) and pose AP / MPJPE of a shelf14 poses file."""
    from mvgnn.data.readers import read_skeletons
    from mvgnn.io import read_poses
    from mvgnn.metrics import pose_ap, shelf_pcp3d
    from mvgnn.paths import data_root

    poses = read_poses(poses_file)
    truth = read_skeletons(data_root() / "shelf" / "4d_association" / "gt.txt")
    truth = [{a: p[:14] for a, p in frame.items()} for frame in truth]
    by_number = {f.frame: f for f in poses.frames}
    frames = [by_number[300 + k] for k in range(len(truth))]
    pcp = shelf_pcp3d([f.poses for f in frames], truth)
    ap = pose_ap([f.poses for f in frames], [f.scores for f in frames], truth)
    return {"pcp": pcp, "ap": ap.as_dict()}


def detector_joint_stats(poses_file: Path) -> list[str]:
    """Rows on the BODY_25 joints canonical15 lacks, triangulated from the detections: how
    often each is found for the people scoring >= 0.3, and its median distance to the
    joint of the chain it hangs from (a body's proportions: a check, not a score)."""
    import numpy as np

    from mvgnn.io import read_poses
    from mvgnn.skeletons import get_skeleton

    poses = read_poses(poses_file)
    skel = get_skeleton("body25")
    people = np.concatenate([f.poses[f.scores >= 0.3] for f in poses.frames])
    rows = []
    for joint, parent in (("nose", "neck"), ("left_eye", "nose"), ("right_ear", "neck"),
                          ("left_big_toe", "left_ankle"), ("left_heel", "left_ankle"),
                          ("right_small_toe", "right_ankle")):  # fmt: skip
        a, b = people[:, skel.index(joint)], people[:, skel.index(parent)]
        found = np.isfinite(a).all(-1)
        both = found & np.isfinite(b).all(-1)
        distance = np.linalg.norm(a[both] - b[both], axis=-1)
        rows.append(f"| {joint} | {100 * found.mean():.0f} % | {parent} | "
                    f"{np.median(distance):.0f} |")  # fmt: skip
    return [f"{len(people)} people scoring >= 0.3 over the 301 frames.", "",
            "| joint | found | from | median distance (mm) |", "| --- | ---: | --- | ---: |",
            *rows]  # fmt: skip


def infer_median(output: str) -> float:
    found = re.search(r"; ([\d.]+) ms per frame \(median of (\d+) frames", output)
    return float(found.group(1))


def main() -> None:
    work = Path(tempfile.mkdtemp(prefix="mvgnn_user_door_"))
    rows, timings = [], {}
    try:
        calibration = write_folders(work)
        for name in ("body25", "body25_candidates", "coco17"):
            start = time.perf_counter()
            out = shell(f"mvgnn-infer rig={calibration} detections={name}/ "
                        f"output_skeleton=shelf14 hydra.run.dir=door_{name}", work)  # fmt: skip
            timings[name] = (infer_median(out), time.perf_counter() - start)
            rows.append((f"`mvgnn-infer` on OpenPose JSON, {name}", door_scores(
                work / f"door_{name}" / "poses.json")))  # fmt: skip
        shell(f"mvgnn-infer rig={calibration} detections=body25/ output_skeleton=body25 "
              "pictures=0 hydra.run.dir=door_body25_out", work)  # fmt: skip
        extra_joints = detector_joint_stats(work / "door_body25_out" / "poses.json")
        for label, extra in (("all candidates", ""), ("people only", " data.ungrouped=false")):
            shell(f"mvgnn-eval data=shelf{extra} progress=false hydra.run.dir=eval", work)
            metrics = json.loads((work / "eval" / "metrics.json").read_text())["metrics"]
            rows.append((f"`mvgnn-eval data=shelf{extra}` ({label})", metrics))
            shutil.rmtree(work / "eval")
        bench = "mvgnn-bench people=[4] accuracy_scenes=0 real_accuracy=false "
        bench += "volumetric_detector=null space_sizes=[] flops=false hydra.run.dir=bench"
        shell(bench, work)
        report = json.loads((work / "bench" / "bench.json").read_text())
    finally:
        shutil.rmtree(work, ignore_errors=True)
    chain_ms = _bench_total(report)

    def pcp_cells(result) -> list[str]:
        if isinstance(result, dict) and "pcp" in result:
            pcp, ap = result["pcp"], result["ap"]
            values = [pcp.per_actor[a] for a in (0, 1, 2)] + [pcp.average]
            return [f"{v:.1f}" for v in values] + [f"{ap['AP@25']:.1f}", f"{ap['MPJPE']:.1f}"]
        values = [result[f"pcp/actor {a}"] for a in (0, 1, 2)] + [result["pcp/average"]]
        return [f"{v:.1f}" for v in values] + [f"{result['pose/AP@25']:.1f}",
                                               f"{result['pose/MPJPE']:.1f}"]  # fmt: skip

    lines = [
        "# The user's door against the evaluator (real Shelf, 301 frames)",
        "",
        "Command: `python experiments/user_door.py` (2-core CPU, one torch thread; bare "
        "defaults: the default chain, `pipeline=realtime_seeded`, CRG compiled). The Shelf "
        "BODY_25 candidates are assembled into people by OpenPose's greedy PAF rule "
        "(`mvgnn.data.paf_parse`) and written as OpenPose `--write_json` folders "
        "(`mvgnn.data.readers.write_openpose_folder`), then run through `mvgnn-infer "
        "rig=calibration.json detections=FOLDER/ output_skeleton=shelf14` and scored with the "
        "evaluator's scorer (Shelf-14 by `canonical15_to_shelf14_4da`, fixed in advance). "
        "Nothing here was chosen on these frames.",
        "",
        "| input | actor 0 | actor 1 | actor 2 | PCP3D | AP@25 | MPJPE (mm) |",
        "| --- | ---: | ---: | ---: | ---: | ---: | ---: |",
    ]
    lines += [f"| {name} | " + " | ".join(pcp_cells(result)) + " |" for name, result in rows]
    lines += [
        "",
        "- `body25`: what OpenPose writes by default (people only); `body25_candidates`: with "
        "`--part_candidates` (every candidate, the evaluator's input); `coco17`: the same "
        "people with only COCO-17's joints (no neck, no mid-hip).",
        "",
        "Speed, the same chain on this machine in the same call: `mvgnn-infer` per frame (the "
        "median after the 3 warm-up frames, from its summary) against `mvgnn-bench` at 5 views "
        f"and 4 people (the chain after 2D detection, median): bench {chain_ms:.1f} ms.",
        "",
        "| input | infer median (ms) | infer / bench | whole run (s, warm-up and setup in) |",
        "| --- | ---: | ---: | ---: |",
    ]
    lines += [f"| {name} | {ms:.1f} | {ms / chain_ms:.2f} | {whole:.0f} |"
              for name, (ms, whole) in timings.items()]  # fmt: skip
    lines += [
        "",
        "BODY_25 out of BODY_25 in (`output_skeleton=body25`, the people-only folder): the "
        "joints canonical15 has no place for (face, feet) triangulated from each person's "
        "detections (`mvgnn.models.detector_joints`):",
        "",
        *extra_joints,
    ]
    text = "\n".join(lines) + "\n"
    (RESULTS / "user_door.md").write_text(text)
    print(text)


def _bench_total(report: dict) -> float:
    """The median ms of the whole chain after 2D detection at 4 people in a bench.json."""
    return float(report["stages"]["total"]["4"])


if __name__ == "__main__":
    main()
