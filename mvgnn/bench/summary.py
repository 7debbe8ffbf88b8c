"""What a benchmark report says beside its numbers: the paper's Titan X figures
(:data:`PAPER_MS`, :func:`paper_comparison`), the markdown tables of ``bench.md``
(:func:`to_markdown`) and the cost-against-size figure ``scaling.png``."""

from __future__ import annotations

from pathlib import Path


def _row(label: str, cells) -> str:
    return f"| {label} | " + " | ".join(cells) + " |"


#: The paper's batch-1 times on a Titan X (ms; its table "Memory and runtime analysis"): MMG,
#: CRG, PRG per person, and VoxelPose's cuboid proposal network (its pose network: 52 ms per
#: person).
PAPER_MS = {"mmg": 2.4, "crg": 5.6, "prg_per_person": 6.8, "volumetric": 26.0}


def paper_comparison(report: dict, people: str | None = None) -> list[dict]:
    """The measured stages beside the paper's Titan X figures (:data:`PAPER_MS`) at one
    people count (default: 4 if measured, else the largest): per stage the paper's ms, ours
    and the ratio ours / paper. PRG is per person found (the paper's figure is per person)."""
    counts = list(report["stages"]["total"])
    if people is None:
        people = "4" if "4" in counts else counts[-1]
    found = report.get("people_found", {}).get(people) or 0.0
    ours = {
        "mmg": report["stages"]["mmg"][people],
        "crg": report["stages"]["crg"][people],
        "prg_per_person": report["stages"]["prg"][people] / found if found > 0 else None,
        "volumetric": (report.get("volumetric_ms") or {}).get(people),
    }
    return [
        {
            "stage": stage,
            "people": people,
            "paper_ms": paper,
            "ms": ours[stage],
            "ratio": None if ours[stage] is None else ours[stage] / paper,
        }
        for stage, paper in PAPER_MS.items()
    ]


def to_markdown(report: dict) -> str:
    """The report's tables as markdown."""
    people = list(report["stages"]["total"])

    def per_count(label, row, fmt="{:.1f}"):
        return _row(label, [fmt.format(row[n]) if n in row else "" for n in people])

    lines = [
        f"Machine: {report['machine']}; device {report.get('device', 'cpu')}; "
        f"{report['threads']} torch thread(s); torch "
        f"{report['torch']}; {report['views']} views; medians of {report['repeats']} runs x "
        f"{report['scenes_per_count']} scenes per count; matmul rate "
        f"{report['matmul_gflops']:.0f} GFLOP/s; peak RSS {report['peak_rss_mb']:.0f} MB.",
        "",
        _row("stage (ms)", [f"{n} people" for n in people]),
        "| --- |" + " ---: |" * len(people),
        *(per_count(stage, row) for stage, row in report["stages"].items()),
        per_count("graph stages (sum)", report["total_graph_ms"]),
    ]
    if report.get("volumetric_ms"):
        lines.append(per_count("volumetric detector", report["volumetric_ms"]))
    lines.append(per_count("CRG queries / frame", report["crg_queries"], "{:.0f}"))
    lines.append(per_count("people found", report["people_found"]))
    if "machine_fraction" in report:
        lines += [
            "",
            "Share of the machine's matmul rate reached (FLOPs / time / rate):",
            "",
            _row("stage", [f"{n} people" for n in people]),
            "| --- |" + " ---: |" * len(people),
        ]
        for stage, row in report["machine_fraction"].items():
            if row:
                lines.append(per_count(stage, {n: 100 * v for n, v in row.items()}, "{:.1f} %"))
    rows = paper_comparison(report)
    lines += [
        "",
        f"Beside the paper's Titan X figures, {rows[0]['people']} people (PRG per person found):",
        "",
        "| stage | paper (ms) | here (ms) | here / paper |",
        "| --- | ---: | ---: | ---: |",
    ]
    for row in rows:
        if row["ms"] is not None:
            lines.append(
                f"| {row['stage']} | {row['paper_ms']:.1f} | {row['ms']:.1f} | {row['ratio']:.2f} |"
            )
    for key, where in (
        ("centre_accuracy", "synthetic test scenes"),
        ("centre_accuracy_shelf", "real Shelf test frames"),
    ):
        table = report.get(key)
        if not table:
            continue
        if "skipped" in table:
            lines += ["", f"Centres on the {where}: skipped ({table['skipped']})."]
            continue
        lines += [
            "",
            f"| centres, {where} | AP@100 | AP@150 | mAP | mAR | MPJPE (mm) | frames |",
            "| --- | ---: | ---: | ---: | ---: | ---: | ---: |",
        ]
        for name, row in table.items():
            lines.append(
                _row(
                    name,
                    [f"{row[k]:.1f}" for k in ("AP@100", "AP@150", "mAP", "mAR", "MPJPE")]
                    + [str(row["frames"])],
                )
            )
    if report.get("space_scaling"):
        lines += [
            "",
            "| space (mm on a side) | CRG ms | volumetric ms | voxels |",
            "| ---: | ---: | ---: | ---: |",
        ]
        for side, row in report["space_scaling"].items():
            vol = "skipped" if row["volumetric_ms"] is None else f"{row['volumetric_ms']:.1f}"
            lines.append(f"| {side} | {row['crg_ms']:.1f} | {vol} | {row['volumetric_voxels']} |")
    return "\n".join(lines) + "\n"


def _plot_scaling(report: dict, path: Path) -> None:
    """Cost against people and against the space size (PNG)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    figure = Figure(figsize=(10, 4))
    FigureCanvasAgg(figure)
    ax = figure.add_subplot(1, 2, 1)
    people = [int(n) for n in report["stages"]["total"]]
    for stage in ("mmg", "crg", "prg", "total"):
        ax.plot(people, list(report["stages"][stage].values()), marker="o", label=stage)
    if report.get("volumetric_ms"):
        ax.plot(people, list(report["volumetric_ms"].values()), marker="s", label="volumetric")
    ax.set(xlabel="people", ylabel="ms per frame", yscale="log", title="cost against people")
    ax.legend()
    scaling = report.get("space_scaling") or {}
    ax = figure.add_subplot(1, 2, 2)
    if scaling:
        sides = [int(s) / 1000 for s in scaling]
        ax.plot(sides, [r["crg_ms"] for r in scaling.values()], marker="o", label="CRG")
        vol = [
            (s, r["volumetric_ms"])
            for s, r in zip(sides, scaling.values(), strict=True)
            if r["volumetric_ms"] is not None
        ]
        if vol:
            ax.plot(*zip(*vol, strict=True), marker="s", label="volumetric")
        ax.legend()
    title = f"cost against space size ({report.get('views')} views)"
    ax.set(
        xlabel="capture space (m on a side)",
        ylabel="ms per frame",
        xscale="log",
        yscale="log",
        title=title,
    )
    figure.tight_layout()
    figure.savefig(path, dpi=100)
