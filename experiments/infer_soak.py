"""``mvgnn-infer`` over a 10,000-frame OpenPose folder with flat memory: the resident memory of
the console script, run as a user types it, sampled while it reads, estimates and writes.

The folder: the 301 real Shelf frames' OpenPose people (OpenPose's greedy PAF parse of
4D-Association's BODY_25 detections, as ``--write_json`` writes them) repeated under frame
numbers 0..N-1, five camera folders (``$MVGNN_DATA``; the data must be there). Flat means:
after the warm-up the RSS stops growing (the last sample within a few MB of the sample at
10 % of the run).

    python experiments/infer_soak.py [--frames 10000] [--every 1.0]

Writes experiments/results/infer_soak.md.
"""

from __future__ import annotations

import argparse
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

RESULTS = Path(__file__).resolve().parent / "results"


def rss_mb(pid: int) -> float | None:
    """The resident set size (MB) of process ``pid``, from /proc (None once it has ended)."""
    try:
        with open(f"/proc/{pid}/statm", encoding="ascii") as f:
            pages = int(f.read().split()[1])
    except (FileNotFoundError, ProcessLookupError):
        return None
    return pages * os.sysconf("SC_PAGE_SIZE") / 2**20


def write_folder(out: Path, frames: int) -> Path:
    """The Shelf people as an OpenPose folder of ``frames`` frames (the 301 repeated)."""
    from mvgnn.data.paf_parse import openpose_frames
    from mvgnn.data.readers import (
        DetectionFrame,
        read_4dassoc_detection_views,
        read_rig,
        write_openpose_folder,
    )
    from mvgnn.paths import data_root

    folder = data_root() / "shelf" / "4d_association"
    rig = read_rig(folder / "calibration.json")
    views = read_4dassoc_detection_views(folder / "detection", rig)
    shelf = list(openpose_frames(views, range(len(views[0])), rig.names))

    def repeated():
        for number in range(frames):
            yield DetectionFrame(number, shelf[number % len(shelf)].people)

    write_openpose_folder(out, repeated(), rig.names, prefix="shelf")
    return folder / "calibration.json"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--frames", type=int, default=10000)
    parser.add_argument("--every", type=float, default=1.0, help="seconds between samples")
    parser.add_argument("--out", default=str(RESULTS / "infer_soak.md"))
    args = parser.parse_args()
    work = Path(tempfile.mkdtemp(prefix="mvgnn_infer_soak_"))
    try:
        start = time.perf_counter()
        calibration = write_folder(work / "openpose", args.frames)
        written_s = time.perf_counter() - start
        command = (f"mvgnn-infer rig={calibration} detections=openpose/ pictures=0 "
                   "progress=false hydra.run.dir=run")  # fmt: skip
        scripts = Path(sys.executable).parent
        env = os.environ | {"PATH": f"{scripts}{os.pathsep}{os.environ['PATH']}"}
        start = time.perf_counter()
        with open(work / "console.log", "w") as console:
            process = subprocess.Popen(
                ["bash", "-c", f"exec {command}"], cwd=work, env=env, stdout=console,
                stderr=subprocess.STDOUT,
            )  # fmt: skip
            samples = []
            while process.poll() is None:
                value = rss_mb(process.pid)
                if value is not None:
                    samples.append((time.perf_counter() - start, value))
                time.sleep(args.every)
        output = (work / "console.log").read_text()
        if process.returncode != 0:
            raise SystemExit(f"{command} failed:\n{output[-3000:]}")
        total_s = time.perf_counter() - start
        summary = next(line for line in output.splitlines() if " frames (" in line)
        size_mb = (work / "run" / "poses.json").stat().st_size / 2**20
    finally:
        shutil.rmtree(work, ignore_errors=True)
    at = {p: min(samples, key=lambda s, p=p: abs(s[0] - p * total_s))[1] for p in (0.1, 0.5)}
    last, peak = samples[-1][1], max(v for _, v in samples)
    lines = [
        f"# mvgnn-infer over {args.frames:,} frames: resident memory",
        "",
        f"Command: `python experiments/infer_soak.py --frames {args.frames}` (2-core CPU), which "
        f"writes the folder ({written_s:.0f} s) and runs, in it, `{command}` (bare defaults: "
        f"the default chain, compiled). The run took {total_s:.0f} s; its summary line:",
        "",
        "    " + summary.split("] - ", 1)[-1],
        "",
        f"RSS at 10 % of the run {at[0.1]:.0f} MB, at 50 % {at[0.5]:.0f} MB, at the end "
        f"{last:.0f} MB (peak {peak:.0f} MB): growth from 10 % to the end "
        f"{last - at[0.1]:+.1f} MB. poses.json: {size_mb:.1f} MB.",
        "",
        "| s | RSS (MB) |",
        "| ---: | ---: |",
    ]
    step = max(1, len(samples) // 20)
    lines += [f"| {t:.0f} | {v:.1f} |" for t, v in samples[::step]]
    text = "\n".join(lines) + "\n"
    Path(args.out).write_text(text)
    print(text)


if __name__ == "__main__":
    main()
