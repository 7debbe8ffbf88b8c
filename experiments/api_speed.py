"""The Python API's speed against the console scripts': building the shipped chain for a rig,
and the time per frame without the user touching thread settings.

* Build: ``mvgnn.PosePipeline.shipped(rig=frames)`` with an empty threshold cache (the
  clustering threshold chosen on 100 synthetic scenes of the rig), again in the same
  process, and in a new process with the cache filled (``import lightning`` excluded: the
  build is timed after it).
* Per frame: the default chain on the first 30 real Shelf frames, three ways round-robin in
  one process (the machine's speed drifts): as the console scripts run it (one torch thread
  for the whole process), as the API runs it now (each frame on one thread, the caller's
  setting given back), and as the API ran before (the process's default threads, here 2).
  Eager and compiled (``compile: true``, compiled before the timing); on an idle machine and
  with another process keeping one core busy (where the second thread waits for it).

    python experiments/api_speed.py [--frames 30] [--rounds 9]

Writes experiments/results/api_speed.md.
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

RESULTS = Path(__file__).resolve().parent / "results"

_BUILD = """
import time, lightning, mvgnn
from mvgnn.data.datamodules import ShelfDataModule
frame = ShelfDataModule().dataset[0]
start = time.perf_counter()
import mvgnn.pipeline, mvgnn.models.crg, mvgnn.models.mmg, mvgnn.models.prg
imported = time.perf_counter()
mvgnn.PosePipeline.shipped(rig=frame)
print(imported - start, time.perf_counter() - imported)
"""


def build_times(cache: Path) -> dict:
    import mvgnn
    from mvgnn.data.datamodules import ShelfDataModule

    os.environ["MVGNN_CACHE"] = str(cache)
    frame = ShelfDataModule().dataset[0]
    times = {}
    for label in ("first (empty cache)", "again, same process"):
        start = time.perf_counter()
        mvgnn.PosePipeline.shipped(rig=frame)
        times[label] = time.perf_counter() - start
    done = subprocess.run([sys.executable, "-c", _BUILD], capture_output=True, text=True,
                          env=os.environ | {"MVGNN_CACHE": str(cache)}, check=True)  # fmt: skip
    imports, build = map(float, done.stdout.strip().splitlines()[-1].split())
    times["new process, cache filled: importing the chain's modules"] = imports
    times["new process, cache filled: the build"] = build
    return times


_BUSY = "while True: pass"


def per_frame(frames, compile_networks: bool, rounds: int, busy: bool = False) -> dict:
    """Median ms per frame of the three ways; ``busy``: while another process keeps one of
    the cores busy (a user's other work), where a second thread has to wait for it."""
    hog = subprocess.Popen([sys.executable, "-c", _BUSY]) if busy else None
    try:
        return _per_frame(frames, compile_networks, rounds)
    finally:
        if hog is not None:
            hog.kill()
            hog.wait()


def _per_frame(frames, compile_networks: bool, rounds: int) -> dict:
    import torch

    import mvgnn

    cli = mvgnn.PosePipeline.shipped(rig=frames[0], compile=compile_networks, torch_threads=None)
    api = mvgnn.PosePipeline.shipped(rig=frames[0], compile=compile_networks)
    default_threads = torch.get_num_threads()

    def as_cli():
        torch.set_num_threads(1)  # what the console scripts do for the whole process
        try:
            return [cli(f) for f in frames]
        finally:
            torch.set_num_threads(default_threads)

    ways = {
        "console scripts (1 thread, whole process)": as_cli,
        "API now (1 thread a frame, scoped)": lambda: list(api.stream(frames)),
        f"API before ({default_threads} threads)": lambda: [cli(f) for f in frames],
    }
    for run in ways.values():  # warm-up: compiles, caches
        run()
    times = {name: [] for name in ways}
    for r in range(rounds):
        names = list(ways)[r % len(ways) :] + list(ways)[: r % len(ways)]
        for name in names:
            start = time.perf_counter()
            ways[name]()
            times[name].append(1e3 * (time.perf_counter() - start) / len(frames))
    return {name: statistics.median(v) for name, v in times.items()}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--frames", type=int, default=30)
    parser.add_argument("--rounds", type=int, default=9)
    args = parser.parse_args()
    import lightning  # noqa: F401 - its import (seconds) is not the build's

    from mvgnn.data.datamodules import ShelfDataModule

    with tempfile.TemporaryDirectory() as cache:
        build = build_times(Path(cache))
        dataset = ShelfDataModule().dataset
        frames = [dataset[k] for k in range(args.frames)]
        speeds = {
            f"{mode}, {load}": per_frame(frames, mode == "compiled", args.rounds, load != "idle")
            for mode in ("eager", "compiled")
            for load in ("idle", "one core busy with another process")
        }
    lines = [
        "# The Python API against the console scripts",
        "",
        f"Command: `python experiments/api_speed.py --frames {args.frames} --rounds "
        f"{args.rounds}` (2-core CPU; the default chain, `pipeline=realtime_seeded`).",
        "",
        "| build of `PosePipeline.shipped(rig=...)` | s |",
        "| --- | ---: |",
        *(f"| {k} | {v:.2f} |" for k, v in build.items()),
        "",
        f"Time per frame, first {args.frames} real Shelf frames, median of {args.rounds} "
        "round-robin rounds (ms):",
        "",
        "| | " + " | ".join(next(iter(speeds.values()))) + " |",
        "| --- |" + " ---: |" * 3,
    ]
    for mode, row in speeds.items():
        first = next(iter(row.values()))
        cells = [f"{ms:.1f} ({ms / first:.2f}x)" for ms in row.values()]
        lines.append(f"| {mode} | " + " | ".join(cells) + " |")
    text = "\n".join(lines) + "\n"
    (RESULTS / "api_speed.md").write_text(text)
    print(text)


if __name__ == "__main__":
    main()
