"""The README's main job runs and prints what it measured."""

from __future__ import annotations

import re

from mvgnn.demo import main


def test_demo_synthetic_part_triangulates_back_and_robust_beats_dlt(capsys, monkeypatch, tmp_path):
    main(["--data", str(tmp_path), "--people", "2", "--outliers", "0.2", "--scenes", "3"])
    out = capsys.readouterr().out
    chain = re.search(r"pose mAP ([\d.]+) \(before PRG ([\d.]+)\), MPJPE ([\d.]+) mm", out)
    assert chain is not None and 0.0 <= float(chain.group(1)) <= 100.0
    errors = {
        name: float(mm)
        for name, mm in re.findall(r"(weighted DLT|robust) .*?MPJPE\s+([\d.]+) mm", out)
    }
    assert set(errors) == {"weighted DLT", "robust"}
    assert errors["robust"] < 20.0 < errors["weighted DLT"]
    assert "Real Shelf data not found" in out


def test_demo_real_part_reproduces_the_reference_pcp(capsys, data_dir):
    main(["--data", str(data_dir), "--people", "1", "--scenes", "2"])
    out = capsys.readouterr().out
    assert "average over actors 0, 1, 2: 96.3" in out
    # The shipped chain on the real detections (experiments/results/shelf_pcp.md: 96.8).
    assert "average over actors 0, 1, 2: 96.8" in out
    median = float(re.search(r"median ([\d.]+) px", out).group(1))
    assert 10.0 < median < 20.0
