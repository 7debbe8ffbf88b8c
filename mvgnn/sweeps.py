"""``mvgnn-collect-sweep``: gather an ``mvgnn-eval -m`` sweep into one markdown table.

Each job folder of a Hydra multirun (``<number>_<overrides>``, see ``conf/hydra/default.yaml``;
older sweeps: ``<number>``) holds ``metrics.json`` (written by ``mvgnn-eval``) and
``.hydra/overrides.yaml``; one row per job, in job order: its swept overrides, then centre
AP, mAR, MPJPE, matching F1, CRG queries per frame and ms per frame, and the pose columns
where any job scored poses (pose AP, mAP, MPJPE after PRG; MPJPE before PRG and PRG's
improvement; Shelf PCP3D before / after PRG), blank for a job without them.

    mvgnn-collect-sweep multirun/eval/<date>/<time> --out experiments/results/X.md

Only the standard library and PyYAML: the command answers at once (no torch, no Lightning).
"""

from __future__ import annotations

import argparse
import json
import re
from pathlib import Path

import yaml

__all__ = ["COLUMNS", "POSE_COLUMNS", "collect", "job_folders", "main", "table"]

COLUMNS = ("AP@50", "AP@100", "AP@150", "mAP", "mAR", "MPJPE", "match_f1")
POSE_COLUMNS = (
    "pose/AP@50",
    "pose/AP@100",
    "pose/mAP",
    "pose/mAR",
    "pose/MPJPE",
    "initial/MPJPE",
    "PRG gain %",
    "initial_pcp/average",
    "pcp/average",
)


def _value(m: dict, column: str) -> float | None:
    if column == "PRG gain %":
        before, after = m.get("initial/MPJPE"), m.get("pose/MPJPE")
        return None if before is None or after is None else 100 * (before - after) / before
    return m.get(column)


def job_folders(sweep: Path) -> list[Path]:
    """The job folders of the multirun folder ``sweep`` that wrote a ``metrics.json``, in job
    order (``hydra.job.num``). A job folder is found at any depth: a value with a ``/`` in
    a folder name nests folders."""
    jobs = [p.parent for p in Path(sweep).rglob("metrics.json") if (p.parent / ".hydra").is_dir()]
    return sorted(jobs, key=lambda job: (_job_number(job), str(job)))


def _job_number(job: Path) -> int:
    """``hydra.job.num`` of a job folder: the folder name's leading number, else its
    ``.hydra/hydra.yaml``."""
    found = re.match(r"(\d+)(_|$)", job.name)
    if found:
        return int(found.group(1))
    try:
        record = yaml.safe_load((job / ".hydra" / "hydra.yaml").read_text())
        return int(record["hydra"]["job"]["num"])
    except (OSError, yaml.YAMLError, KeyError, TypeError, ValueError):
        return 10**9


def collect(sweep: Path) -> tuple[list[str], list[list[str]], list[str]]:
    """The swept keys, the table's rows (one per job: the keys' values, then the metric
    columns) and the pose columns present, of the multirun folder ``sweep``."""
    sweep = Path(sweep)
    jobs = job_folders(sweep)
    if not jobs:
        raise FileNotFoundError(f"{sweep}: no job folder with a metrics.json")
    metrics = [json.loads((job / "metrics.json").read_text())["metrics"] for job in jobs]
    pose = [c for c in POSE_COLUMNS if any(_value(m, c) is not None for m in metrics)]
    every = [
        dict(
            o.split("=", 1) for o in yaml.safe_load((job / ".hydra" / "overrides.yaml").read_text())
        )
        for job in jobs
    ]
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


def table(
    sweep: Path,
    title: str = "mvgnn-eval sweep",
    command: str = "",
    columns: list[str] | None = None,
    notes: str | None = None,
) -> str:
    """The markdown table of the multirun folder ``sweep``; ``columns``: only these metric
    columns (the swept keys always stay; an unknown one is a ValueError)."""
    keys, rows, pose = collect(sweep)
    header = [*keys, *COLUMNS, "queries/frame", "ms/frame", *pose]
    if columns:
        unknown = set(columns) - set(header)
        if unknown:
            raise ValueError(f"--columns: {sorted(unknown)} not among {header[len(keys) :]}")
        kept = list(range(len(keys))) + [header.index(c) for c in columns]
        header = [header[i] for i in kept]
        rows = [[row[i] for i in kept] for row in rows]
    lines = [f"# {title}", ""]
    if command:
        lines += [f"Command: `{command}`", ""]
    lines += ["| " + " | ".join(header) + " |", "|" + " ---: |" * len(header)]
    lines += ["| " + " | ".join(r) + " |" for r in rows]
    if notes:
        lines += ["", notes.rstrip()]
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None, prog: str = "mvgnn-collect-sweep") -> None:
    parser = argparse.ArgumentParser(prog=prog, description=__doc__.split("\n\n")[0])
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
    args = parser.parse_args(argv)
    try:
        notes = args.notes.read_text() if args.notes else None
        text = table(args.sweep, args.title, args.command, args.columns, notes)
    except ValueError as err:
        parser.error(str(err))
    except (OSError, KeyError, yaml.YAMLError) as err:  # not a sweep folder (or not all of one)
        parser.exit(1, f"{prog}: error: {args.sweep}: {type(err).__name__}: {err}\n")
    print(text)
    if args.out:
        args.out.write_text(text)


if __name__ == "__main__":
    main()
