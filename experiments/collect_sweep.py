"""Gather an ``mvgnn-eval -m`` sweep into one markdown table.

Each job directory of a Hydra multirun holds ``metrics.json`` (written by ``mvgnn-eval``)
and ``.hydra/overrides.yaml``; one row per job: its swept overrides, then centre AP, mAR,
MPJPE, matching F1, CRG queries per frame and ms per frame, and the pose columns where any
job scored poses (pose AP, mAP, MPJPE after PRG; MPJPE before PRG and PRG's improvement;
Shelf PCP3D before / after PRG), blank for a job without them.

    python experiments/collect_sweep.py multirun/eval/<date>/<time> --out experiments/results/X.md
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import yaml

COLUMNS = ("AP@50", "AP@100", "AP@150", "mAP", "mAR", "MPJPE", "match_f1")
POSE_COLUMNS = ("pose/AP@50", "pose/AP@100", "pose/mAP", "pose/mAR", "pose/MPJPE", "initial/MPJPE",
                "PRG gain %", "initial_pcp/average", "pcp/average")  # fmt: skip


def _value(m: dict, column: str) -> float | None:
    if column == "PRG gain %":
        before, after = m.get("initial/MPJPE"), m.get("pose/MPJPE")
        return None if before is None or after is None else 100 * (before - after) / before
    return m.get(column)


def collect(sweep: Path) -> tuple[list[str], list[list[str]], list[str]]:
    jobs = sorted((p for p in sweep.iterdir() if (p / "metrics.json").exists()), key=_job_number)
    if not jobs:
        raise FileNotFoundError(f"{sweep}: no job directory with a metrics.json")
    metrics = [json.loads((job / "metrics.json").read_text())["metrics"] for job in jobs]
    pose = [c for c in POSE_COLUMNS if any(_value(m, c) is not None for m in metrics)]
    every = [dict(o.split("=", 1) for o in yaml.safe_load(
        (job / ".hydra" / "overrides.yaml").read_text()
    )) for job in jobs]  # fmt: skip
    swept = yaml.safe_load((sweep / "multirun.yaml").read_text())["hydra"]["sweeper"]["params"]
    # A sweep given on the command line (not in a config's sweeper.params): the overrides
    # that differ between the jobs.
    keys = list(swept or {k: 0 for o in every for k in o if len({e.get(k) for e in every}) > 1})
    rows = []
    for overrides, m in zip(every, metrics, strict=True):
        queries = m["queries_per_frame"]
        rows.append(
            [overrides.get(k, "") for k in keys]
            + [f"{m[c]:.2f}" for c in COLUMNS]
            + ["" if queries != queries else f"{queries:.0f}", f"{m['ms_per_frame']:.1f}"]
            + ["" if _value(m, c) is None else f"{_value(m, c):.2f}" for c in pose]
        )
    return keys, rows, pose


def _job_number(path: Path) -> int:
    return int(path.name) if path.name.isdigit() else 10**9


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("sweep", type=Path, help="the multirun directory")
    parser.add_argument("--out", type=Path, default=None, help="write the table here (.md)")
    parser.add_argument("--title", default="mvgnn-eval sweep")
    parser.add_argument("--command", default="", help="the command that ran the sweep")
    parser.add_argument(
        "--columns",
        nargs="+",
        default=None,
        help="keep only these metric columns (the swept keys always stay)",
    )
    parser.add_argument("--notes", type=Path, default=None, help="markdown to append")
    args = parser.parse_args()
    keys, rows, pose = collect(args.sweep)
    header = [*keys, *COLUMNS, "queries/frame", "ms/frame", *pose]
    if args.columns:
        unknown = set(args.columns) - set(header)
        if unknown:
            parser.error(f"--columns: {sorted(unknown)} not among {header[len(keys) :]}")
        kept = list(range(len(keys))) + [header.index(c) for c in args.columns]
        header = [header[i] for i in kept]
        rows = [[row[i] for i in kept] for row in rows]
    lines = [f"# {args.title}", ""]
    if args.command:
        lines += [f"Command: `{args.command}`", ""]
    lines += ["| " + " | ".join(header) + " |", "|" + " ---: |" * len(header)]
    lines += ["| " + " | ".join(r) + " |" for r in rows]
    if args.notes:
        lines += ["", args.notes.read_text().rstrip()]
    table = "\n".join(lines) + "\n"
    print(table)
    if args.out:
        args.out.write_text(table)


if __name__ == "__main__":
    main()
