"""A run's folder cannot mislead: an earlier run's outputs are replaced or the run refused, a
failed run leaves FAILED, a write that fails names its file."""

from __future__ import annotations

import errno
import os
import subprocess
import sys
import warnings

import pytest
from hydra import compose, initialize_config_module
from hydra.core.global_hydra import GlobalHydra

from mvgnn.io.run_folder import FAILED, claim_outputs, mark_failed, writing

CHEAP = ["pipeline=epi_tri", "threshold=0.8", "progress=false", "pictures=1"]


def test_an_earlier_runs_outputs_are_refused_or_replaced(tmp_path):
    (tmp_path / "poses.json").write_text("{}")
    (tmp_path / "pictures").mkdir()
    (tmp_path / "pictures" / "a.png").write_bytes(b"png")
    (tmp_path / FAILED).write_text("old")
    (tmp_path / "mine.txt").write_text("the user's")
    with pytest.raises(ValueError, match=r"overwrite: .* already holds poses\.json, pictures/ of "
                                         r"an earlier run; pass overwrite=true"):  # fmt: skip
        claim_outputs(tmp_path, files=["poses.json"], folders=["pictures"])
    assert (tmp_path / "poses.json").exists()  # refused: nothing touched
    claim_outputs(tmp_path, files=["poses.json"], folders=["pictures"], overwrite=True)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["mine.txt"]
    assert claim_outputs(tmp_path / "new", files=["poses.json"]) == tmp_path / "new"
    assert not (tmp_path / "new").exists()  # nothing created before the run writes


def test_an_output_of_the_other_kind_is_never_removed(tmp_path):
    (tmp_path / "poses.json").mkdir()
    (tmp_path / "pictures").write_text("a file")
    for files, folders in ((["poses.json"], []), ([], ["pictures"])):
        with pytest.raises(ValueError, match="this is another kind"):
            claim_outputs(tmp_path, files=files, folders=folders, overwrite=True)
    assert (tmp_path / "poses.json").is_dir() and (tmp_path / "pictures").is_file()


def test_a_failure_marker_and_a_named_write_error(tmp_path):
    assert mark_failed(tmp_path / "absent", "boom") is None
    marker = mark_failed(tmp_path, "mvgnn-infer: error: boom")
    assert marker.read_text() == "mvgnn-infer: error: boom\n"
    with pytest.raises(OSError) as info, writing(tmp_path / "poses.json"):
        raise OSError(errno.EFBIG, "File too large")
    assert info.value.filename == str(tmp_path / "poses.json")
    assert info.value.errno == errno.EFBIG


@pytest.fixture(scope="module")
def user_files(tmp_path_factory):
    from mvgnn.data.datamodules import SyntheticDataModule
    from mvgnn.data.readers import load_shipped_rig, write_detections, write_rig_yaml
    from mvgnn.data.user_frames import frames_to_detections

    folder = tmp_path_factory.mktemp("user")
    scenes = SyntheticDataModule("shelf", test_size=5).dataset("test")
    write_detections(folder / "dets.json",
                     frames_to_detections([scenes.frame(i) for i in range(5)]))  # fmt: skip
    write_rig_yaml(load_shipped_rig("shelf"), folder / "rig.yaml")
    return folder


def _infer(user_files, run, *overrides):
    from mvgnn.infer import infer

    GlobalHydra.instance().clear()
    with initialize_config_module(config_module="mvgnn.conf", version_base="1.3"):
        inputs = [f"rig={user_files / 'rig.yaml'}", f"detections={user_files / 'dets.json'}"]
        cfg = compose("infer", [*inputs, *CHEAP, *overrides])
    cfg.paths.output_dir = str(run)
    return infer(cfg)


def test_a_rerun_into_the_same_folder_is_refused_or_replaces_it(user_files, tmp_path, monkeypatch):
    from mvgnn.pipeline import PosePipeline

    run = tmp_path / "run"
    _infer(user_files, run)
    first = (run / "poses.json").read_bytes()
    with pytest.raises(ValueError, match=r"already holds poses\.json, pictures/"):
        _infer(user_files, run)
    assert (run / "poses.json").read_bytes() == first
    # A rerun with overwrite=true that dies halfway leaves no earlier poses.json behind.
    calls = []
    call = PosePipeline.__call__

    def dying(self, frame):
        calls.append(frame.index)
        if len(calls) == 3:
            raise RuntimeError("killed")
        return call(self, frame)

    monkeypatch.setattr(PosePipeline, "__call__", dying)
    with pytest.raises(RuntimeError, match="killed"):
        _infer(user_files, run, "overwrite=true")
    assert not (run / "poses.json").exists() and not (run / "pictures").exists()


def test_a_failed_console_run_leaves_failed_with_its_message(user_files, tmp_path, monkeypatch,
                                                             capsys):  # fmt: skip
    from mvgnn.infer import main

    run = tmp_path / "run"
    GlobalHydra.instance().clear()
    monkeypatch.setattr(sys, "argv", ["mvgnn-infer", f"rig={user_files / 'rig.yaml'}",
                                      f"detections={tmp_path / 'none.json'}", *CHEAP,
                                      f"hydra.run.dir={run}"])  # fmt: skip
    with pytest.raises(SystemExit) as info, warnings.catch_warnings():
        warnings.simplefilter("ignore")
        main()
    GlobalHydra.instance().clear()
    assert info.value.code == 1
    marker = (run / FAILED).read_text()
    assert marker.startswith("mvgnn-infer: error: ") and "none.json" in marker
    assert "infer.log" in marker and "none.json" in (run / "infer.log").read_text()
    assert "none.json" in capsys.readouterr().err


@pytest.mark.slow
def test_a_file_size_limit_is_one_line_naming_the_file(user_files, tmp_path):
    """``ulimit -f``: the poses file cannot grow; the message names it (Python ignores
    SIGXFSZ, so the write raises instead of the process dying)."""
    scripts = os.path.dirname(sys.executable)
    command = (f"ulimit -f 16; mvgnn-infer rig={user_files / 'rig.yaml'} "
               f"detections={user_files / 'dets.json'} {' '.join(CHEAP)} pictures=0 "
               f"hydra.run.dir={tmp_path / 'run'}")  # fmt: skip
    done = subprocess.run(["bash", "-c", command], capture_output=True, text=True, timeout=600,
                          env=os.environ | {"PATH": f"{scripts}:{os.environ['PATH']}"})  # fmt: skip
    errors = [line for line in done.stderr.splitlines() if "error" in line]
    assert done.returncode == 1, done.stderr[-2000:]
    assert "Traceback" not in done.stderr
    assert errors and errors[0].endswith("run/poses.json: File too large")
    assert (tmp_path / "run" / FAILED).exists()
    assert not (tmp_path / "run" / "poses.json").exists()


def test_mvgnn_eval_refuses_a_folder_with_an_earlier_run_and_a_negative_frame_count(tmp_path):
    from mvgnn.evaluate import evaluate

    GlobalHydra.instance().clear()
    with initialize_config_module(config_module="mvgnn.conf", version_base="1.3"):
        cfg = compose("eval", ["data=synthetic_shelf", "data.test_size=2", "~pipeline",
                               "matcher=epipolar", "threshold=0.8", "estimator=null"])  # fmt: skip
        bad = compose("eval", ["data=synthetic_shelf", "frames=-5"])
    cfg.paths.output_dir = bad.paths.output_dir = str(tmp_path)
    with pytest.raises(ValueError, match=r"frames: -5, expected at least 1 test frame"):
        evaluate(bad)
    (tmp_path / "metrics.json").write_text("{}")
    with pytest.raises(ValueError, match=r"already holds metrics\.json of an earlier run"):
        evaluate(cfg)
    assert (tmp_path / "metrics.json").read_text() == "{}"


@pytest.mark.parametrize(
    ("overrides", "prepare", "message"),
    [
        (["output="], None, r"output: '' is not a file name"),
        ([], "poses.json/", r"output: .*poses\.json is a folder, expected a file"),
        (["pictures=2"], "pictures", r"pictures: .*pictures is a file, expected a folder"),
    ],
)
def test_bad_output_paths_are_refused_before_anything_is_read(user_files, tmp_path, overrides,
                                                              prepare, message):  # fmt: skip
    run = tmp_path / "run"
    run.mkdir()
    if prepare == "poses.json/":
        (run / "poses.json").mkdir()
    elif prepare:
        (run / prepare).write_text("a file")
    with pytest.raises(ValueError, match=message):
        _infer(tmp_path, run, *overrides)  # tmp_path holds no rig nor detections: not read


def test_a_console_rerun_into_the_same_folder_is_refused_before_hydra_writes_there(
    user_files, tmp_path, monkeypatch, capsys
):
    from mvgnn.infer import main

    run = tmp_path / "run"
    argv = ["mvgnn-infer", f"rig={user_files / 'rig.yaml'}", *CHEAP, f"hydra.run.dir={run}"]

    def console(*extra):
        GlobalHydra.instance().clear()
        monkeypatch.setattr(sys, "argv", [*argv, *extra])
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                main()
        except SystemExit as done:
            return done.code
        finally:
            GlobalHydra.instance().clear()
        return 0

    assert console(f"detections={user_files / 'dets.json'}") == 0
    overrides = (run / ".hydra" / "overrides.yaml").read_text()
    assert console("detections=other.json") == 2  # refused before anything is written
    assert (run / ".hydra" / "overrides.yaml").read_text() == overrides
    assert "already holds poses.json, pictures/ of an earlier run" in capsys.readouterr().err
    assert console(f"detections={user_files / 'dets.json'}", "overwrite=true") == 0
