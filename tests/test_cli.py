"""The console scripts' shared command line (``mvgnn.cli``): ``--help`` from the configs,
one-line errors with their exit statuses, the type check of the composed config, and the
progress of evaluation and training in both modes (bar on a terminal, log lines otherwise).

The scripts run in this process (``main()`` with a patched ``sys.argv``); two cases run the
installed scripts from outside the repository, to prove that path (and the lazy imports)."""

from __future__ import annotations

import importlib
import io
import logging
import os
import shutil
import subprocess
import sys
from importlib.resources import files

import pytest
import yaml
from hydra.core.global_hydra import GlobalHydra

from mvgnn import cli
from mvgnn.cli import NULL_DEFAULT_TYPES, ConfigError, app_config, user_message

MODULES = {"infer": "mvgnn.infer", "eval": "mvgnn.evaluate", "train": "mvgnn.train",
           "bench": "mvgnn.bench", "demo": "mvgnn.demo"}  # fmt: skip
APPS = sorted(MODULES)
INFER = ["rig=shelf", "detections=d.json"]  # the required keys, for the checks that run first


def _main(app: str, monkeypatch, *argv: str) -> int:
    """``mvgnn-<app> argv...`` in this process; its exit status."""
    GlobalHydra.instance().clear()
    monkeypatch.setattr(sys, "argv", [f"mvgnn-{app}", *argv])
    try:
        importlib.import_module(MODULES[app]).main()
    except SystemExit as exit_:
        return 0 if exit_.code is None else exit_.code
    finally:
        GlobalHydra.instance().clear()
    return 0


def _error_lines(capsys) -> list[str]:
    return capsys.readouterr().err.strip().splitlines()


# ------------------------------------------------------------------------------- --help


@pytest.mark.parametrize("app", APPS)
def test_help_lists_every_key_group_option_and_examples(app, monkeypatch, capsys):
    assert _main(app, monkeypatch, "--help") == 0
    out = capsys.readouterr().out
    config = app_config(app)
    lines = out.splitlines()
    for key in config.keys.values():
        row = next(line for line in lines if line.startswith(f"  {key.name}=")
                   or line.startswith(f"  {key.name}.KEY"))  # fmt: skip
        assert key.comment[:40] in row, (key.name, row)
    conf = files("mvgnn.conf")
    for group in config.groups:
        row = next(line for line in lines if line.startswith(f"  {group.name}="))
        options = sorted(p.name[:-5] for p in conf.joinpath(group.name).iterdir()
                         if p.name.endswith(".yaml"))  # fmt: skip
        assert f"options: {', '.join(options)}" in row, row
    assert "  hydra/launcher=basic" in out and "local_parallel" in out
    examples = out.split("examples:\n", 1)[1].split("\n\n", 1)[0].splitlines()
    assert 2 <= len(examples) <= 3 and all(e.startswith(f"  mvgnn-{app}") for e in examples)
    assert out.startswith(f"mvgnn-{app}: ") and f"mvgnn-{app} --hydra-help" in out


def test_help_shows_the_keys_as_the_command_line_sets_them(monkeypatch, capsys):
    assert _main("eval", monkeypatch, "pipeline=epi_tri", "frames=7", "--help") == 0
    out = capsys.readouterr().out
    assert "  matcher=epipolar " in out and "  frames=7 " in out and "  pipeline=epi_tri " in out
    assert _main("infer", monkeypatch, "--help") == 0
    out = capsys.readouterr().out
    assert "  rig=???  " in out and "  pictures=3  " in out
    assert "frames drawn, evenly spaced over the sequence (0: none)" in out


def test_hydra_help_and_cfg_still_work(monkeypatch, capsys):
    assert _main("eval", monkeypatch, "--hydra-help") == 0
    assert capsys.readouterr().out.startswith("Hydra (")
    # --cfg prints the composed config, required keys left at ??? included: no checks.
    assert _main("infer", monkeypatch, "--cfg", "job") == 0
    assert "rig: ???" in capsys.readouterr().out


def test_every_key_has_a_comment_and_every_null_default_a_type():
    import mvgnn.pipeline

    for app in APPS:
        config = app_config(app)
        for key in config.keys.values():
            assert key.comment, f"conf/{key.source}: {key.name} has no comment (--help shows it)"
            if key.default is None and key.source == f"{app}.yaml":
                assert key.kind is not None, (
                    f"{app}: {key.name} (null) is not in NULL_DEFAULT_TYPES"
                )
        assert set(NULL_DEFAULT_TYPES.get(app, {})) <= set(config.keys), app
    # The chain's keys are mvgnn.pipeline.build_pipeline's to check: none here.
    chain = yaml.safe_load(files("mvgnn.conf").joinpath("pipeline_defaults.yaml").read_text())
    assert set(chain) <= set(mvgnn.pipeline.PIPELINE_KEYS)
    assert all(app_config("eval").keys[k].kind is None for k in chain)


def test_yaml_comments_are_read_with_their_continuation_lines():
    text = (
        "# header\n"
        "defaults:\n  - data: shelf   # the frames\n  - _self_\n\n"
        "a: 1        # one\n             # and more\n"
        "b: 'x # y'  # quoted\n"
        "# above c\n"
        "c: [1, 2]\n"
        "d:\n  e: 1   # nested: not d's\n"
    )
    keys, entries = cli.yaml_comments(text)
    assert keys == {
        "defaults": "header",
        "a": "one and more",
        "b": "quoted",
        "c": "above c",
        "d": "",
    }
    assert entries == {"data": "the frames", "_self_": ""}


# ------------------------------------------------------------------------------ errors


def test_a_missing_required_key_is_one_line_and_status_2(monkeypatch, capsys, tmp_path):
    monkeypatch.chdir(tmp_path)
    assert _main("infer", monkeypatch, "detections=d.json") == 2
    (line,) = _error_lines(capsys)
    assert line.startswith("mvgnn-infer: error: rig is required: calibration file")
    assert "shipped rig name (shelf, campus)" in line
    assert line.endswith("; e.g. mvgnn-infer rig=my_rig.yaml detections=detections.json")
    assert _main("infer", monkeypatch) == 2
    (line,) = _error_lines(capsys)
    assert "rig and detections are required" in line
    assert not (tmp_path / "outputs").exists()  # checked before Hydra makes a run directory


@pytest.mark.parametrize(
    ("app", "overrides", "message"),
    [
        ("infer", [*INFER, "pictures=many"],
         "pictures: 'many' is not an integer (frames drawn, evenly spaced"),
        ("eval", ["torch_threads=two"], "torch_threads: 'two' is not an integer or null"),
        ("eval", ["progress=maybe"], "progress: 'maybe' is not true or false"),
        ("infer", [*INFER, "space_size=8000"], "space_size: 8000 is not a list of 3 numbers"),
        ("bench", ["space_sizes=8000"], "space_sizes: 8000 is not a list of integers"),
        ("bench", ["people=[1,two]"], "people: [1, 'two'] is not a list of integers"),
        ("train", ["stages=mmg"], "stages: 'mmg' is not a list of strings or null"),
        ("demo", ["pictures=3"], "pictures: 3 is not true or false"),
        ("eval", ["frames=all"], "frames: 'all' is not an integer or null (at most this many"),
    ],
)  # fmt: skip
def test_a_wrong_type_names_the_key_and_the_value(app, overrides, message, monkeypatch, capsys,
                                                  tmp_path):  # fmt: skip
    monkeypatch.chdir(tmp_path)
    assert _main(app, monkeypatch, *overrides) == 2
    (line,) = _error_lines(capsys)
    assert line.startswith(f"mvgnn-{app}: error: {message}"), line
    assert not (tmp_path / "outputs").exists()


def test_right_types_pass_the_check():
    from hydra import compose, initialize_config_module

    GlobalHydra.instance().clear()
    with initialize_config_module(config_module="mvgnn.conf", version_base="1.3"):
        cfg = compose("infer", [*INFER, "space_size=[8000,8000,2000]", "torch_threads=null",
                                "min_score=0", "output=123", "fps=25"])  # fmt: skip
        assert cli.config_problems(cfg, app_config("infer")) == []
        cfg = compose("train", ["stages=[mmg,crg]", "seed=null", "stage_overrides={mmg: []}"])
        assert cli.config_problems(cfg, app_config("train")) == []


@pytest.mark.parametrize(
    ("app", "overrides", "message"),
    [
        ("eval", ["thresold=0.5"], "thresold: no such key (did you mean threshold"),
        ("train", ["data.trian_size=4"],
         "data.trian_size: no such key (did you mean data.train_size"),
        ("eval", ["pipeline=epi_triangulation"],
         "pipeline: no option 'epi_triangulation' (options: "),
        ("eval", ["matcher=epipolar,learned"],
         "matcher=epipolar,learned: a list is matcher=[epipolar,learned]"),
        ("infer", [*INFER, "~progres"], "~progres: no such key to delete (did you mean progress?)"),
    ],
)  # fmt: skip
def test_unknown_keys_and_options_are_one_line(app, overrides, message, monkeypatch, capsys):
    assert _main(app, monkeypatch, *overrides) == 2
    (line,) = _error_lines(capsys)
    assert line.startswith(f"mvgnn-{app}: error: {message}"), line


def test_an_override_hydra_cannot_read_is_told_how_to_quote(monkeypatch, capsys):
    # What the shell makes of: mvgnn-infer rig=shelf detections=my files/det.json
    assert _main("infer", monkeypatch, "rig=shelf", "detections=my", "files/det.json") == 2
    (line,) = _error_lines(capsys)
    assert line.startswith("mvgnn-infer: error: cannot read 'files/det.json'")
    assert line.endswith("""e.g. 'detections="my files/det.json"'""")
    assert _main("infer", monkeypatch, "rig=shelf", "detections=cam(1).json") == 2
    (line,) = _error_lines(capsys)
    assert line.endswith("""e.g. 'detections="cam(1).json"'""")


def test_a_user_error_of_the_run_is_one_line_and_in_the_log(monkeypatch, capsys, tmp_path):
    run = tmp_path / "run"
    status = _main("infer", monkeypatch, "rig=shelf", f"detections={tmp_path / 'none.json'}",
                   f"hydra.run.dir={run}")  # fmt: skip
    assert status == 1
    first, second = _error_lines(capsys)
    assert first.startswith("mvgnn-infer: error: ") and "none.json" in first
    assert second == f"mvgnn-infer: the traceback is in {run / 'infer.log'}"
    logged = (run / "infer.log").read_text()
    assert "mvgnn-infer: error: " in logged and "Traceback (most recent call last)" in logged


def test_hydra_full_error_shows_the_tracebacks(monkeypatch, tmp_path):
    monkeypatch.setenv("HYDRA_FULL_ERROR", "1")
    with pytest.raises(ConfigError, match="rig is required"):
        _main("infer", monkeypatch, "detections=d.json")
    with pytest.raises(ValueError, match=r"none\.json"):  # the reader's own error, raised
        _main("infer", monkeypatch, "rig=shelf", f"detections={tmp_path / 'none.json'}",
              f"hydra.run.dir={tmp_path / 'run'}")  # fmt: skip


def test_a_sweeps_jobs_are_checked_each(monkeypatch, capsys, tmp_path):
    status = _main("eval", monkeypatch, "-m", "frames=one,two", "estimator=null",
                   f"hydra.sweep.dir={tmp_path}")  # fmt: skip
    assert status == 1
    err = capsys.readouterr().err
    assert "mvgnn-eval: error: frames: 'one' is not an integer or null" in err
    assert "Traceback" not in err
    # The job ran too, in its folder named by its number and overrides.
    job = tmp_path / "1_estimator=null,frames=two"
    assert "frames: 'two'" in (job / "evaluate.log").read_text()


def test_user_messages():
    from hydra.errors import InstantiationException

    from mvgnn.data.predictions import PredictionsError
    from mvgnn.data.readers import ReaderError
    from mvgnn.skeletons import SkeletonError

    # The project's user errors are ValueErrors: caught as one without importing them.
    assert all(issubclass(e, ValueError) for e in (ReaderError, PredictionsError, SkeletonError))
    assert user_message(ValueError("bad\n  full_key: data.x\n  object_type=dict")) == "data.x: bad"
    missing = FileNotFoundError(2, "No such file or directory", "rig.yaml")
    assert user_message(missing) == "rig.yaml: No such file or directory"
    assert user_message(RuntimeError("a bug")) is None and user_message(KeyError("k")) is None
    try:
        try:
            raise ValueError("root: not a folder")
        except ValueError as cause:
            raise InstantiationException("Error in call...\nfull_key: data") from cause
    except InstantiationException as err:
        assert user_message(err) == "data: root: not a folder"


# ----------------------------------------------------------------------------- progress


def test_evaluation_progress_logs_every_10_percent_off_a_terminal(caplog):
    from mvgnn.evaluation import progress

    frames = list(range(20))
    assert progress(frames, "frames", False) is frames
    with caplog.at_level(logging.INFO, logger="mvgnn.evaluation"):
        assert list(progress(frames, "frames", True)) == frames  # stderr is captured: no tty
    lines = [r.getMessage() for r in caplog.records if r.name == "mvgnn.evaluation"]
    assert len(lines) == 10
    assert lines[0].startswith("frames: 2/20 frames (10%)")
    assert lines[-1].startswith("frames: 20/20 frames (100%)")


def test_evaluation_progress_is_a_bar_on_a_terminal(monkeypatch, caplog):
    from mvgnn.evaluation import progress

    class Terminal(io.StringIO):
        def isatty(self):
            return True

    terminal = Terminal()
    monkeypatch.setattr(sys, "stderr", terminal)
    with caplog.at_level(logging.INFO, logger="mvgnn.evaluation"):
        assert list(progress(range(5), "centres", True)) == list(range(5))
    assert "centres:" in terminal.getvalue() and "frame" in terminal.getvalue()
    assert not [r for r in caplog.records if r.name == "mvgnn.evaluation"]


def test_the_training_progress_callback(monkeypatch):
    from hydra import compose, initialize_config_module
    from hydra.utils import instantiate
    from lightning.pytorch.callbacks import ProgressBar

    from mvgnn import callbacks

    logged = callbacks.training_progress()
    assert isinstance(logged, ProgressBar)  # stdout is captured: not a terminal
    assert not isinstance(callbacks.training_progress(enabled=False), ProgressBar)
    monkeypatch.setattr(callbacks, "_is_terminal", lambda stream: True)
    assert not isinstance(callbacks.training_progress(), ProgressBar)  # Lightning's own bar
    monkeypatch.undo()
    GlobalHydra.instance().clear()
    with initialize_config_module(config_module="mvgnn.conf", version_base="1.3"):
        on = compose("train", [])
        off = compose("train", ["trainer.enable_progress_bar=false"])
    assert isinstance(instantiate(on.callbacks.progress), ProgressBar)
    # Lightning refuses a progress-bar callback with enable_progress_bar=false: none then.
    assert not isinstance(instantiate(off.callbacks.progress), ProgressBar)


@pytest.mark.filterwarnings("ignore::UserWarning")  # Lightning's remarks on the tiny run
def test_training_logs_every_10_percent_off_a_terminal(caplog, tmp_path):
    import lightning as L
    import torch
    from torch.utils.data import DataLoader

    from mvgnn import callbacks

    class Tiny(L.LightningModule):
        def __init__(self):
            super().__init__()
            self.layer = torch.nn.Linear(2, 1)

        def training_step(self, batch, index):
            loss = self.layer(batch).pow(2).mean()
            self.log("train/loss", loss, prog_bar=True)
            return loss

        def test_step(self, batch, index):
            return self.layer(batch).sum()

        def configure_optimizers(self):
            return torch.optim.SGD(self.parameters(), lr=0.01)

    data = DataLoader(torch.randn(10, 2), batch_size=1)
    trainer = L.Trainer(max_epochs=2, callbacks=[callbacks.training_progress()], logger=False,
                        enable_checkpointing=False, enable_model_summary=False,
                        accelerator="cpu", default_root_dir=tmp_path)  # fmt: skip
    with caplog.at_level(logging.INFO, logger="mvgnn.callbacks"):
        trainer.fit(Tiny(), train_dataloaders=data)
        trainer.test(trainer.lightning_module, dataloaders=data, verbose=False)
    lines = [r.getMessage() for r in caplog.records if r.name == "mvgnn.callbacks"]
    training = [line for line in lines if line.startswith("training: ") and "%" in line]
    assert [line.split("%")[0] for line in training] == [
        f"training: {p}" for p in range(10, 101, 10)
    ]
    assert training[0].startswith("training: 10% (epoch 1/2, batch 2/10)")
    assert "train/loss" in training[-1]
    assert any(line.startswith("training: done, 2 epoch(s)") for line in lines)
    assert sum(line.startswith("testing: ") for line in lines) == 10


# --------------------------------------------------------------- the installed scripts


def _installed(script: str) -> str:
    path = shutil.which(script) or os.path.join(os.path.dirname(sys.executable), script)
    if not os.path.exists(path):
        pytest.skip(f"{script} is not installed (pip install -e .)")
    return path


def test_the_installed_help_answers_without_torch_or_lightning(tmp_path):
    env = {**os.environ, "PYTHONWARNINGS": "ignore"}
    command = [sys.executable, "-X", "importtime", _installed("mvgnn-train"), "--help"]
    done = subprocess.run(command, cwd=tmp_path, capture_output=True, text=True, env=env,
                          timeout=60)  # fmt: skip
    assert done.returncode == 0, done.stderr[-2000:]
    assert "stage_jobs=1" in done.stdout and "model=mmg" in done.stdout
    imported = {line.rsplit("|", 1)[-1].strip() for line in done.stderr.splitlines()}
    assert not {m for m in imported if m.split(".")[0] in ("torch", "lightning")}


def test_the_installed_script_exits_2_on_a_missing_key(tmp_path):
    done = subprocess.run([_installed("mvgnn-infer"), "detections=d.json"], cwd=tmp_path,
                          capture_output=True, text=True, timeout=60)  # fmt: skip
    assert done.returncode == 2
    (line,) = done.stderr.strip().splitlines()
    assert line.startswith("mvgnn-infer: error: rig is required")
    assert list(tmp_path.iterdir()) == []
