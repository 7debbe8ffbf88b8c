"""The red-team pass, rerunnable: bad inputs handed to the console scripts as a
user types them, each in a fresh folder, and what the user sees.

Every case is one command line (``mvgnn-infer ...``, ``mvgnn-eval ...``, ``mvgnn-train ...``,
``mvgnn-bench ...``) run in a subprocess under a memory limit and a timeout; its outcome is
one of:

* ``code ran``: a hostile checkpoint's payload left its marker file;
* ``crash``: the process was killed, ran out of its time (a hang) or memory, or died in a
  ``MemoryError`` / ``RecursionError``;
* ``traceback``: it stopped with Python's traceback on the console;
* ``refused``: it stopped with a message and no traceback (``one line`` when the error is at
  most two lines; ``named`` when it names the key or the file);
* ``silent wrong output``: it ran and wrote something wrong without an error (the case's
  check says what), ``wrong output, warned``: the same with a warning that says so;
* ``ran``: it ran and its output is right (with a warning where the input deserved one).

``--code DIR`` runs the scripts of another checkout with the same cases, for the before /
after counts: e.g. the commit the first red-team pass was made on,

    git worktree add /tmp/before 3ab1a1f && ln -s ../conf /tmp/before/mvgnn/conf
    python experiments/red_team.py --code /tmp/before --out experiments/results/red_team_before.md
    python experiments/red_team.py                     # this checkout

(the link puts the old ``conf/`` where ``pkg://mvgnn.conf`` finds it without an install).

Writes experiments/results/red_team.md (``--out`` to write elsewhere).
"""

from __future__ import annotations

import argparse
import http.server
import json
import os
import pickle
import shutil
import signal
import subprocess
import sys
import tempfile
import threading
import time
from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

RESULTS = Path(__file__).resolve().parent / "results"
ROOT = Path(__file__).resolve().parent.parent
MEMORY_KB = 8 * 2**20  # ulimit -v: 8 GiB, so a runaway allocation fails instead of the box
TIMEOUT_S = 300

APPS = {"mvgnn-infer": "mvgnn.infer", "mvgnn-eval": "mvgnn.evaluate",
        "mvgnn-train": "mvgnn.train", "mvgnn-bench": "mvgnn.bench"}  # fmt: skip
CHEAP = "pipeline=epi_tri threshold=0.8 progress=false pictures=0"
BENCH = ("people=[1] scenes=1 repeats=1 warmup=0 space_sizes=[] accuracy_scenes=0 "
         "real_accuracy=false flops=false")  # fmt: skip
TRAIN = ("model=mmg data.train_size=2 data.val_size=2 data.test_size=2 data.batch_size=2 "
         "trainer.max_epochs=1 logger=none")  # fmt: skip


@dataclass
class Case:
    """A bad input: its name, the issue's group, a setup writing its files into the folder
    (returning what the command's ``{placeholders}`` take), the command line, and for a
    command that runs to its end a check of its output (``None``: right; else what is
    wrong). ``marker``: the hostile payload's file, whose existence means code ran."""

    name: str
    group: str
    command: str
    setup: Callable[[Path, dict], dict] | None = None
    check: Callable[[Path, dict], str | None] | None = None
    hostile: bool = False


# --- the files the cases start from --------------------------------------------------------
def base_files(folder: Path) -> dict:
    """A valid rig (the shipped Shelf rig as mvgnn YAML), six synthetic scenes' detections
    (mvgnn JSON, canonical15) and the same as an OpenPose BODY_25 folder."""
    sys.path.insert(0, str(ROOT))
    from mvgnn.data.datamodules import SyntheticDataModule
    from mvgnn.data.readers import load_shipped_rig, write_detections, write_rig_yaml
    from mvgnn.data.user_frames import frames_to_detections

    rig = load_shipped_rig("shelf")
    write_rig_yaml(rig, folder / "rig.yaml")
    scenes = SyntheticDataModule("shelf", test_size=6).dataset("test")
    sequence = frames_to_detections([scenes.frame(i) for i in range(6)])
    write_detections(folder / "dets.json", sequence)
    return {"rig": folder / "rig.yaml", "dets": folder / "dets.json"}


def openpose_folder(folder: Path, numbers: dict[str, list[int]]) -> Path:
    """An OpenPose BODY_25 folder of the base scenes: camera -> its frame numbers (the
    scenes in turn)."""
    from mvgnn.data.readers import read_detections
    from tests._people import canonical_as_body25

    sequence = read_detections(folder / "dets.json")
    root = folder / "openpose"
    for camera, frames in numbers.items():
        (root / camera).mkdir(parents=True)
        view = sequence.views.index(camera)
        for k, number in enumerate(frames):
            people = canonical_as_body25(sequence.frames[k % len(sequence.frames)][view])
            entry = {"people": [{"pose_keypoints_2d": p.reshape(-1).tolist()} for p in people]}
            (root / camera / f"cam_{number}_keypoints.json").write_text(json.dumps(entry))
    return root


class _Hostile:
    """A pickle whose loading runs code: it creates the marker file."""

    def __init__(self, marker: str):
        self.marker = marker

    def __reduce__(self):
        return (open, (self.marker, "w"))


def hostile_server(folder: Path) -> tuple[str, Path, list, Callable[[], None]]:
    """A loopback HTTP server of a hostile checkpoint: its URL, the marker, the requests
    it received, and its stop."""
    marker = folder / "PAYLOAD_RAN"
    payload = pickle.dumps({"state_dict": _Hostile(str(marker))})
    requests: list[str] = []

    class Handler(http.server.BaseHTTPRequestHandler):
        def do_GET(self):
            requests.append(self.path)
            self.send_response(200)
            self.send_header("Content-Length", str(len(payload)))
            self.end_headers()
            self.wfile.write(payload)

        def log_message(self, *args):
            pass

    server = http.server.ThreadingHTTPServer(("127.0.0.1", 0), Handler)
    threading.Thread(target=server.serve_forever, daemon=True).start()

    def stop() -> None:
        server.shutdown()
        server.server_close()  # the listening socket too, or it is left to the collector

    return f"http://127.0.0.1:{server.server_address[1]}/x.ckpt", marker, requests, stop


# --- setups ------------------------------------------------------------------------------------
def _rig_edit(edit) -> Callable[[Path, dict], dict]:
    def setup(folder: Path, files: dict) -> dict:
        import yaml

        data = yaml.safe_load(files["rig"].read_text())
        edit(data)
        (folder / "bad_rig.yaml").write_text(yaml.safe_dump(data))
        return {"bad_rig": folder / "bad_rig.yaml"}

    return setup


def _in_metres(data) -> None:
    for camera in data["cameras"]:
        camera["t"] = [v / 1000 for v in camera["t"]]


def _one_camera_far(data) -> None:
    data["cameras"][2]["t"] = [v + 1.0e6 for v in data["cameras"][2]["t"]]


def _camera_1e9(data) -> None:
    data["cameras"][2]["t"] = [v + 1.0e9 for v in data["cameras"][2]["t"]]


def _text(name: str, text: str) -> Callable[[Path, dict], dict]:
    def setup(folder: Path, files: dict) -> dict:
        (folder / name).write_text(text)
        return {"file": folder / name}

    return setup


def _alias_bomb(folder: Path, files: dict) -> dict:
    lines = ['a: &a ["lol","lol","lol","lol","lol","lol","lol","lol","lol"]']
    for k in range(1, 9):
        prev, name = chr(ord("a") + k - 1), chr(ord("a") + k)
        lines.append(f"{name}: &{name} [{', '.join(['*' + prev] * 9)}]")
    lines.append("cameras: *i")
    (folder / "bomb.yaml").write_text("\n".join(lines) + "\n")
    return {"file": folder / "bomb.yaml"}


def _memo_bomb(folder: Path, files: dict) -> dict:
    """A 12-byte pickle that stores one object at memo index 2**28: Python's C unpickler
    grows its memo table to that index (GBs) before anything is checked."""
    import struct

    (folder / "pred_bomb.pkl").write_bytes(b"\x80\x02]r" + struct.pack("<I", 2**28) + b".")
    # The reader a Python user calls, its error printed as the console scripts print theirs.
    (folder / "read.py").write_text(
        "import sys\nfrom mvgnn.data.readers import read_voxelpose_predictions\n"
        "try:\n    read_voxelpose_predictions(sys.argv[1])\nexcept ValueError as error:\n"
        "    sys.exit(f'mvgnn-python: error: {error}')\n"
    )
    return {"file": folder / "pred_bomb.pkl"}


def _deep_json(folder: Path, files: dict) -> dict:
    (folder / "deep.json").write_text("[" * 100000 + "]" * 100000)
    return {"file": folder / "deep.json"}


def _fifo(folder: Path, files: dict) -> dict:
    os.mkfifo(folder / "dets_fifo.json")
    return {"file": folder / "dets_fifo.json"}


def _numbered_apart(folder: Path, files: dict) -> dict:
    root = openpose_folder(folder, {"0": [100, 101, 102], "1": [0, 1, 2], "2": [0, 1, 2]})
    return {"op": root}


def _missing_camera(folder: Path, files: dict) -> dict:
    root = openpose_folder(folder, {c: [0, 1, 2] for c in ("0", "1", "2", "3")})
    return {"op": root}


def _negative_index(folder: Path, files: dict) -> dict:
    data = json.loads(files["dets"].read_text())
    data["frames"][3]["index"] = -4
    (folder / "neg.json").write_text(json.dumps(data))
    return {"file": folder / "neg.json"}


def _checkpoint_file(kind: str) -> Callable[[Path, dict], dict]:
    def setup(folder: Path, files: dict) -> dict:
        from mvgnn.assets import checkpoint_path

        path = folder / "bad.ckpt"
        if kind == "truncated":
            path.write_bytes(checkpoint_path("prg").read_bytes()[:4000])
        elif kind == "empty":
            path.write_bytes(b"")
        elif kind == "another module":
            shutil.copy(checkpoint_path("mmg"), path)
        return {"ckpt": path}

    return setup


def _picture_file(folder: Path, files: dict) -> dict:
    (folder / "run").mkdir()
    (folder / "run" / "pictures").write_text("a file")
    return {}


def _poses_folder(folder: Path, files: dict) -> dict:
    (folder / "run" / "poses.json").mkdir(parents=True)
    return {}


def _long_detections(folder: Path, files: dict) -> dict:
    """dets2.json: the scenes repeated to 300 frames, a run long enough to be killed."""
    data = json.loads(files["dets"].read_text())
    frames = [dict(data["frames"][k % len(data["frames"])], index=k) for k in range(300)]
    (folder / "dets2.json").write_text(json.dumps(data | {"frames": frames}))
    return {}


def _spaced(folder: Path, files: dict) -> dict:
    target = folder / "my dets é.json"
    shutil.copy(files["dets"], target)
    return {"spaced": target}


# --- checks of what a command that ran wrote ----------------------------------------------------
def _poses(folder: Path):
    from mvgnn.io import read_poses

    found = sorted(folder.glob("**/poses.json"))
    return read_poses(found[-1]) if found else None


def heights_human(folder: Path, values: dict) -> str | None:
    import numpy as np

    poses = _poses(folder)
    if poses is None:
        return "no poses.json"
    people = [p for f in poses.frames for p in f.poses]
    if not people:
        return "no one found"
    height = float(np.median([np.nanmax(p[:, 2]) - np.nanmin(p[:, 2]) for p in people]))
    return None if 1000 < height < 2200 else f"people {height:.0f} mm tall"


def near_the_rig(folder: Path, values: dict) -> str | None:
    import numpy as np

    poses = _poses(folder)
    if poses is None:
        return "no poses.json"
    centres = [np.nanmean(p, axis=0) for f in poses.frames for p in f.poses]
    if not centres:
        return "no one found"
    far = float(np.median([np.linalg.norm(c[:2]) for c in centres]))
    return None if far < 10000 else f"people {far / 1000:.0f} m from the rig's centre"


def frames_by_number(folder: Path, values: dict) -> str | None:
    poses = _poses(folder)
    if poses is None:
        return "no poses.json"
    numbers = [f.frame for f in poses.frames]
    if numbers != [0, 1, 2, 100, 101, 102]:
        return f"frames {numbers}: the cameras' files fused by position"
    return None


def warned_about_camera(folder: Path, values: dict) -> str | None:
    text = values.get("stderr", "")
    return None if "'4'" in text and "Warning" in text else "camera '4' dropped without a word"


def all_frames(folder: Path, values: dict) -> str | None:
    found = sorted(folder.glob("**/metrics.json"))
    if not found:
        return "no metrics.json"
    frames = json.loads(found[-1].read_text())["frames"]
    return f"{frames} frames evaluated (frames=-5)"


def half_the_people(folder: Path, values: dict) -> str | None:
    found = sorted(folder.glob("**/metrics.json"))
    if not found:
        return "no metrics.json"
    recall = json.loads(found[-1].read_text())["metrics"].get("mAR", 0.0)
    return None if recall > 40 else f"centre mAR {recall:.1f}"


def stale_poses(folder: Path, values: dict) -> str | None:
    """Right when the folder does not show the earlier run's poses as the second run's: the
    second run was refused (its .hydra untouched) or left no poses.json."""
    overrides = folder / "RUN" / ".hydra" / "overrides.yaml"
    poses = folder / "RUN" / "poses.json"
    if poses.exists() and "dets2" in overrides.read_text() and "dets2" not in poses.read_text():
        return "the earlier run's poses.json beside the killed run's overrides"
    return None


CASES = [
    # --- code execution -----------------------------------------------------------------------
    Case("prg_checkpoint is a URL serving a hostile checkpoint", "code execution",
         f"mvgnn-infer rig={{rig}} detections={{dets}} {CHEAP} prg_checkpoint={{url}}",
         hostile=True),
    Case("mmg_checkpoint is a URL serving a hostile checkpoint", "code execution",
         "mvgnn-infer rig={rig} detections={dets} progress=false pictures=0 pipeline=realtime "
         "compile=false mmg_checkpoint={url}", hostile=True),
    Case("refiner_checkpoint is a URL serving a hostile checkpoint", "code execution",
         "mvgnn-infer rig={rig} detections={dets} progress=false pictures=0 pipeline=realtime "
         "compile=false refiner_checkpoint={url}", hostile=True),
    Case("ckpt_path (training resume) is a URL serving a hostile checkpoint", "code execution",
         f"mvgnn-train {TRAIN} ckpt_path={{url}}", hostile=True),
    Case("the bench's volumetric_detector is a URL", "code execution",
         f"mvgnn-bench {BENCH} volumetric_detector={{url}}", hostile=True),
    # --- silent wrong output ------------------------------------------------------------------
    Case("a rig in metres, with a space and a threshold", "silent wrong output",
         f"mvgnn-infer rig={{bad_rig}} detections={{dets}} {CHEAP} space_center=[0,0,1] "
         "space_size=[8,8,2]", _rig_edit(_in_metres), heights_human),
    Case("one camera 1 km off", "silent wrong output",
         f"mvgnn-infer rig={{bad_rig}} detections={{dets}} {CHEAP}", _rig_edit(_one_camera_far),
         near_the_rig),
    Case("OpenPose files numbered 100-102 in one camera, 0-2 in the others",
         "silent wrong output",
         f"mvgnn-infer rig={{rig}} detections={{op}} {CHEAP}", _numbered_apart, frames_by_number),
    Case("a camera folder the rig names but the detections lack", "silent wrong output",
         f"mvgnn-infer rig={{rig}} detections={{op}} {CHEAP}", _missing_camera,
         warned_about_camera),
    Case("mvgnn-eval frames=-5", "silent wrong output",
         "mvgnn-eval data=synthetic_shelf data.test_size=6 frames=-5 pipeline=epi_tri "
         "threshold=0.8 estimator=null prg_checkpoint=null progress=false", None, all_frames),
    Case("a 1 km capture box with CRG", "silent wrong output",
         "mvgnn-eval data=synthetic_shelf data.test_size=6 pipeline=realtime_seeded compile=false "
         "progress=false data.space_center=[0,0,1000] data.space_size=[1000000,1000000,2000]",
         None,
         half_the_people),
    Case("a rerun into the same folder killed with kill -9", "silent wrong output",
         f"mvgnn-infer rig={{rig}} detections={{dets}} {CHEAP} hydra.run.dir=RUN; "
         f"(mvgnn-infer rig={{rig}} detections=dets2.json {CHEAP} hydra.run.dir=RUN & "
         "sleep 20; pkill -9 -P $!; kill -9 $!); true", _long_detections, stale_poses),
    # --- crashes and hangs --------------------------------------------------------------------
    Case("a camera 1e9 mm away", "crash",
         f"mvgnn-infer rig={{bad_rig}} detections={{dets}} {CHEAP}", _rig_edit(_camera_1e9)),
    Case("a 2.4 KB YAML alias bomb as the rig", "crash",
         f"mvgnn-infer rig={{file}} detections={{dets}} {CHEAP}", _alias_bomb),
    Case("a pickle memo bomb as VoxelPose predictions (read_voxelpose_predictions)", "crash",
         f"{sys.executable} read.py {{file}}", _memo_bomb),
    Case("deeply nested JSON as detections", "crash",
         f"mvgnn-infer rig={{rig}} detections={{file}} {CHEAP}", _deep_json),
    Case("/dev/zero as the rig", "crash", f"mvgnn-infer rig=/dev/zero detections={{dets}} {CHEAP}"),
    Case("a named pipe as detections", "crash",
         f"mvgnn-infer rig={{rig}} detections={{file}} {CHEAP}", _fifo),
    Case("search.r0=1e9", "crash",
         "mvgnn-infer rig={rig} detections={dets} progress=false pictures=0 pipeline=realtime "
         "compile=false search.r0=1e9"),
    # --- refusals -----------------------------------------------------------------------------
    Case("no rig", "refusal", f"mvgnn-infer detections={{dets}} {CHEAP}"),
    Case("pictures=many", "refusal", f"mvgnn-infer rig={{rig}} detections={{dets}} {CHEAP} "
         "pictures=many"),
    Case("torch_threads=two", "refusal",
         f"mvgnn-infer rig={{rig}} detections={{dets}} {CHEAP} torch_threads=two"),
    Case("space_size=8000", "refusal",
         f"mvgnn-infer rig={{rig}} detections={{dets}} {CHEAP} space_size=8000"),
    Case("a missing checkpoint file", "refusal",
         f"mvgnn-infer rig={{rig}} detections={{dets}} {CHEAP} prg_checkpoint=nothing.ckpt"),
    Case("a truncated checkpoint", "refusal",
         f"mvgnn-infer rig={{rig}} detections={{dets}} {CHEAP} prg_checkpoint={{ckpt}}",
         _checkpoint_file("truncated")),
    Case("an empty checkpoint", "refusal",
         f"mvgnn-infer rig={{rig}} detections={{dets}} {CHEAP} prg_checkpoint={{ckpt}}",
         _checkpoint_file("empty")),
    Case("another module's weights as prg_checkpoint", "refusal",
         f"mvgnn-infer rig={{rig}} detections={{dets}} {CHEAP} prg_checkpoint={{ckpt}}",
         _checkpoint_file("another module")),
    Case("output=''", "refusal",
         f"mvgnn-infer rig={{rig}} detections={{dets}} {CHEAP} \"output=''\""),
    Case("a folder named poses.json where the poses go", "refusal",
         f"mvgnn-infer rig={{rig}} detections={{dets}} {CHEAP} hydra.run.dir=run",
         _poses_folder),
    Case("pictures is a file", "refusal",
         f"mvgnn-infer rig={{rig}} detections={{dets}} {CHEAP} pictures=2 hydra.run.dir=run",
         _picture_file),
    Case("a negative frame index in the detections", "refusal",
         f"mvgnn-infer rig={{rig}} detections={{file}} {CHEAP}", _negative_index),
    Case("an unquoted path with spaces and non-ASCII characters", "refusal",
         f"mvgnn-infer rig={{rig}} detections={{spaced}} {CHEAP}", _spaced),
    Case("ulimit -f: the poses file cannot be written", "refusal",
         f"ulimit -f 16; mvgnn-infer rig={{rig}} detections={{dets}} {CHEAP}"),
]  # fmt: skip


def _runner(code: Path | None) -> str:
    """A bash prelude defining the app names as functions running ``code``'s modules."""
    lines = [f"ulimit -v {MEMORY_KB}"]
    for app, module in APPS.items():
        call = f"import sys; sys.argv[0] = '{app}'; from {module} import main; main()"
        lines.append(f'{app}() {{ {sys.executable} -c "{call}" "$@"; }}')
    return "\n".join(lines) + "\n"


def run_case(case: Case, folder: Path, files: dict, code: Path | None) -> tuple[str, str]:
    """The case's outcome (see the module docstring) and the console's last error line."""
    values = dict(files)
    stop = None
    if case.hostile:
        values["url"], marker, requests, stop = hostile_server(folder)
    if case.setup is not None:
        values |= case.setup(folder, files)
    command = case.command.format(**values)
    # TORCH_HOME per case: torch.hub caches what it fetched by file name, and a later case
    # would load the earlier case's payload from there without asking the server.
    env = os.environ | {
        "MVGNN_CACHE": str(folder.parent / "cache"),
        "PYTHONPATH": str(code or ROOT),
        "TORCH_HOME": str(folder / "torch"),
    }
    # A session of its own: a hung case's processes (the app under bash) all go on timeout.
    process = subprocess.Popen(["bash", "-c", _runner(code) + command], cwd=folder, env=env,
                               stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                               start_new_session=True)  # fmt: skip
    try:
        _, err = process.communicate(timeout=TIMEOUT_S)
        rc = process.returncode
    except subprocess.TimeoutExpired:
        os.killpg(process.pid, signal.SIGKILL)
        _, err = process.communicate()
        rc = None
    finally:
        if stop is not None:
            stop()
    said = [line for line in err.splitlines() if "rror" in line or "Traceback" in line]
    said = said or [line for line in err.splitlines() if "Warning: " in line]
    last = (said[-1] if said else (err.strip().splitlines() or [""])[-1])[:200]
    if case.hostile and marker.exists():
        return "code ran", last
    if rc is None:
        return f"crash (no end in {TIMEOUT_S} s)", last
    if rc < 0 or "MemoryError" in err or "RecursionError" in err:
        return "crash", last
    if "Traceback (most recent call last)" in err:
        return "traceback", last
    if case.hostile and requests:
        return "fetched the URL", last
    if rc != 0:
        errors = [line for line in err.splitlines() if line.startswith("mvgnn-")]
        shape = "one line" if len(errors) <= 2 else f"{len(errors)} lines"
        named = any(k in last for k in ("=", ":", "/")) or "required" in last
        return f"refused, {shape}{', named' if named else ''}", last
    if case.check is not None:
        values["stderr"] = err
        wrong = case.check(folder, values)
        if wrong is not None:
            warned = "Warning" in err
            return ("wrong output, warned: " if warned else "silent wrong output: ") + wrong, last
    return ("ran, with a warning" if "Warning" in err else "ran"), last


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--code", default=None, help="another checkout's root")
    parser.add_argument("--out", default=str(RESULTS / "red_team.md"))
    parser.add_argument("--only", default=None, help="run the cases whose name holds this")
    args = parser.parse_args()
    code = None if args.code is None else Path(args.code).resolve()
    rows, counts = [], Counter()
    start = time.perf_counter()
    with tempfile.TemporaryDirectory(prefix="mvgnn_red_team_") as work:
        base = Path(work) / "base"
        base.mkdir()
        files = base_files(base)
        for case in CASES:
            if args.only and args.only not in case.name:
                continue
            folder = Path(work) / f"case{len(rows)}"
            shutil.copytree(base, folder)
            files_here = {k: folder / Path(v).name for k, v in files.items()}
            outcome, last = run_case(case, folder, files_here, code)
            last = last.replace(str(folder), "<tmp>").replace(str(code or ROOT), "<code>")
            last = last.replace("|", "\\|")
            rows.append(f"| {case.group} | {case.name} | {outcome} | {last} |")
            counts[outcome.split(":")[0].split(",")[0]] += 1
            print(f"{outcome[:40]:40s} {case.name}", flush=True)
    seconds = time.perf_counter() - start
    which = "this checkout" if code is None else f"`{code}`"
    lines = [
        "# The red-team pass, as a user sees it",
        "",
        f"Command: `python experiments/red_team.py{'' if code is None else ' --code ' + str(code)}`"
        f" ({which}; 2-core CPU, {len(rows)} cases in {seconds:.0f} s, each in a fresh folder, "
        f"memory limited to {MEMORY_KB // 2**20} GiB, {TIMEOUT_S} s at most).",
        "",
        "Outcomes: " + ", ".join(f"{name} {n}" for name, n in sorted(counts.items())) + ".",
        "",
        "| group | case | outcome | the console's last error (or warning) line |",
        "| --- | --- | --- | --- |",
        *rows,
        "",
    ]
    Path(args.out).write_text("\n".join(lines), encoding="utf-8")
    print("\n".join(lines[:5]))


if __name__ == "__main__":
    main()
