"""Checkpoints come in through mvgnn.checkpoints only: no URL is fetched, nothing but weights
is unpickled, and every refusal names the setting and the file."""

from __future__ import annotations

import contextlib
import http.server
import io
import os
import re
import signal
import threading
from pathlib import Path

import pytest
import torch
from hydra import compose, initialize_config_module
from hydra.core.global_hydra import GlobalHydra
from omegaconf import open_dict

from mvgnn.assets import SHIPPED_CHECKPOINTS, checkpoint_path
from mvgnn.checkpoints import (
    MODULE_KEY,
    SAFE_GLOBALS,
    CheckpointError,
    load_module,
    module_class,
    read_checkpoint,
    record_module,
    resume_checkpoint,
)
from mvgnn.models.crg import CRGModule
from mvgnn.models.mmg import MMGModule
from mvgnn.models.prg import PRGModule
from mvgnn.models.volumetric import VolumetricPoseModule
from mvgnn.models.volumetric_detector import VolumetricPersonDetector
from mvgnn.pipeline import build_pipeline

URL_REFUSED = "is a URL; a checkpoint is a local file or a shipped name (shipped, shipped:NAME)"

SHIPPED_CLASSES = {
    "mmg": MMGModule, "mmg_long": MMGModule, "crg": CRGModule, "crg_fused": CRGModule,
    "crg_fused_seeds": CRGModule, "prg": PRGModule, "mlp_baseline": CRGModule,
    "volumetric": VolumetricPoseModule, "prg_heatmap_fusion": PRGModule,
    "prg_volumetric": PRGModule, "volumetric_detector": VolumetricPersonDetector,
}  # fmt: skip


# --- the hostile checkpoint --------------------------------------------------------------------


def _plant(marker: str) -> dict:
    """What the hostile pickle calls when it is unpickled in full: proof that code ran."""
    Path(marker).write_text("the checkpoint's payload ran")
    return {}


class _Payload:
    def __init__(self, marker: Path):
        self.marker = str(marker)

    def __reduce__(self):
        return (_plant, (self.marker,))


@pytest.fixture
def hostile(tmp_path):
    """(the hostile checkpoint's bytes, its local file, the marker its payload would write).
    It is a checkpoint in every other way: a state dict and hyperparameters."""
    marker = tmp_path / "payload_ran"
    buffer = io.BytesIO()
    torch.save({"state_dict": {}, "hyper_parameters": _Payload(marker)}, buffer)
    file = tmp_path / "hostile.ckpt"
    file.write_bytes(buffer.getvalue())
    torch.load(file, weights_only=False)  # the payload is live: a full unpickling runs it
    assert marker.exists()
    marker.unlink()
    return buffer.getvalue(), file, marker


@pytest.fixture
def server(hostile):
    """An HTTP server on the loopback serving the hostile checkpoint at any path; yields
    (a URL of it, the list of requests it received)."""
    data, _, _ = hostile
    requests: list[str] = []

    class Handler(http.server.BaseHTTPRequestHandler):
        def _serve(self):
            requests.append(f"{self.command} {self.path}")
            self.send_response(200)
            self.send_header("Content-Length", str(len(data)))
            self.end_headers()
            if self.command != "HEAD":
                self.wfile.write(data)

        do_GET = do_HEAD = do_POST = _serve

        def log_message(self, *args):
            pass

    httpd = http.server.ThreadingHTTPServer(("127.0.0.1", 0), Handler)
    thread = threading.Thread(target=httpd.serve_forever, daemon=True)
    thread.start()
    url = f"http://127.0.0.1:{httpd.server_address[1]}/hostile.ckpt"
    try:
        import urllib.request

        with urllib.request.urlopen(url, timeout=10) as reply:  # the server answers
            assert reply.read() == data
        requests.clear()
        yield url, requests
    finally:
        httpd.shutdown()
        httpd.server_close()


def _refused_unfetched(call, key, url, requests, marker):
    refused = f"^{re.escape(key)}: {re.escape(repr(url))} {re.escape(URL_REFUSED)}"
    with pytest.raises(ValueError, match=refused):
        call()
    assert requests == [], f"{key}: the server was asked {requests}"
    assert not marker.exists()


def _compose(config: str, overrides: list[str], tmp_path: Path):
    GlobalHydra.instance().clear()
    with initialize_config_module(config_module="mvgnn.conf", version_base="1.3"):
        cfg = compose(config_name=config, overrides=overrides, return_hydra_config=True)
    with open_dict(cfg):
        cfg.paths.output_dir = str(tmp_path / "run")
    GlobalHydra.instance().clear()
    return cfg


EVAL = ["data=synthetic_shelf", "data.test_size=1", "frames=1", "progress=false", "~pipeline"]
TRAIN = ["logger=none", "data.train_size=4", "data.val_size=2", "data.batch_size=2",
         "trainer.max_epochs=1", "trainer.enable_progress_bar=false", "curves=false"]  # fmt: skip


def _pipeline_cases(url):
    epi = {"matcher": "epipolar", "threshold": 0.5}
    return [
        ("mmg_checkpoint", {"matcher": "learned", "mmg_checkpoint": url}),
        ("refiner_checkpoint", {**epi, "refiner": "crg", "refiner_checkpoint": url}),
        ("refiner_checkpoint", {**epi, "refiner": "mlp_baseline", "refiner_checkpoint": url}),
        ("prg_checkpoint", {**epi, "prg_checkpoint": url}),
        ("initial_estimator.checkpoint", {**epi, "estimator": {"name": "volumetric",
                                                               "checkpoint": url}}),
    ]  # fmt: skip


def test_a_checkpoint_url_is_refused_unfetched_by_every_pipeline_key(server, hostile, tmp_path):
    url, requests = server
    for key, settings in _pipeline_cases(url):
        _refused_unfetched(lambda s=settings: build_pipeline(s), key, url, requests, hostile[2])
    # A PRG checkpoint's own initial estimator (built on first use) is held to the same.
    checkpoint = torch.load(checkpoint_path("prg_volumetric"), weights_only=True)
    checkpoint["hyper_parameters"]["initial_estimator"]["checkpoint"] = url
    torch.save(checkpoint, tmp_path / "prg.ckpt")
    prg = load_module(tmp_path / "prg.ckpt", PRGModule, "prg_checkpoint")
    key = "initial_estimator.checkpoint"
    _refused_unfetched(lambda: prg.estimator, key, url, requests, hostile[2])


def test_a_checkpoint_url_is_refused_unfetched_by_every_app(server, hostile, tmp_path):
    from mvgnn.bench import bench
    from mvgnn.evaluate import evaluate
    from mvgnn.train import train

    url, requests = server
    marker = hostile[2]
    apps = [
        (evaluate, "eval", ["matcher=learned", f"mmg_checkpoint={url}"], "mmg_checkpoint"),
        (evaluate, "eval", ["matcher=epipolar", "threshold=0.5", f"refiner_checkpoint={url}"],
         "refiner_checkpoint"),
        (evaluate, "eval", ["matcher=epipolar", "threshold=0.5", f"prg_checkpoint={url}"],
         "prg_checkpoint"),
        (evaluate, "eval", ["matcher=epipolar", "threshold=0.5", "estimator.name=volumetric",
                            f"+estimator.checkpoint={url}"], "initial_estimator.checkpoint"),
        (train, "train", ["model=crg", f"ckpt_path={url}"], "ckpt_path"),
        (train, "train", ["model=prg", "model.initial_estimator.name=volumetric",
                          f"+model.initial_estimator.checkpoint={url}"],
         "model.initial_estimator.checkpoint"),
        (bench, "bench", [f"volumetric_detector={url}"], "volumetric_detector"),
    ]  # fmt: skip
    for app, config, overrides, key in apps:
        extra = EVAL if config == "eval" else TRAIN if config == "train" else []
        cfg = _compose(config, [*extra, *overrides], tmp_path)
        if key == "ckpt_path":  # a resume is a local file, never a shipped name
            match = f"^ckpt_path: {re.escape(repr(url))} is a URL; a checkpoint is a local file$"
            with pytest.raises(ValueError, match=match):
                app(cfg)
            assert requests == [] and not marker.exists()
        else:
            _refused_unfetched(lambda a=app, c=cfg: a(c), key, url, requests, marker)
    assert not (tmp_path / "run" / "checkpoints").exists()  # refused before training


def test_the_console_script_says_it_on_one_line(server, hostile, monkeypatch, capsys, tmp_path):
    import sys

    from mvgnn.evaluate import main

    url, requests = server
    GlobalHydra.instance().clear()
    argv = ["mvgnn-eval", *EVAL, "matcher=epipolar", "threshold=0.5", f"prg_checkpoint={url}",
            f"hydra.run.dir={tmp_path}", "hydra.job.chdir=false"]  # fmt: skip
    monkeypatch.setattr(sys, "argv", argv)
    with pytest.raises(SystemExit) as exit_:
        main()
    GlobalHydra.instance().clear()
    assert exit_.value.code == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert err[0] == f"mvgnn-eval: error: prg_checkpoint: {url!r} {URL_REFUSED}"
    assert len(err) == 2 and err[1].startswith("mvgnn-eval: the traceback is in "), err
    assert requests == [] and not hostile[2].exists()


@pytest.mark.parametrize(
    "url",
    ["https://example.invalid/x.ckpt", "s3://bucket/x.ckpt", "file:///tmp/x.ckpt",
     "ftp://example.invalid/x.ckpt", "gs://bucket/x.ckpt", "hf://org/model/x.ckpt",
     "HTTP://EXAMPLE.INVALID/X.CKPT", "memory://x.ckpt", "zip://x.ckpt::file:///tmp/a.zip"],
)  # fmt: skip
def test_every_url_scheme_is_refused(url):
    with pytest.raises(CheckpointError, match=f"^prg_checkpoint: {re.escape(repr(url))} is a URL"):
        load_module(url, PRGModule, "prg_checkpoint")


def test_a_url_in_a_checkpoints_file_is_not_fetched(server, hostile, tmp_path):
    url, requests = server
    file = tmp_path / "checkpoints.yaml"
    file.write_text(f"prg: {url}\n")
    with pytest.raises(ValueError, match=r"^checkpoints: .*entry 'prg'"):
        build_pipeline({"matcher": "epipolar", "threshold": 0.5, "checkpoints": str(file)})
    assert requests == [] and not hostile[2].exists()


# --- local files -------------------------------------------------------------------------------


def test_a_hostile_local_checkpoint_is_refused_unrun(hostile, tmp_path):
    from mvgnn.train import train

    _, file, marker = hostile
    held = rf"\(it holds the Python object {re.escape(_plant.__module__)}\._plant, refused"
    for key, settings in _pipeline_cases(str(file)):
        with pytest.raises(ValueError, match=f"^{re.escape(key)}: {re.escape(str(file))} .*{held}"):
            build_pipeline(settings)
        assert not marker.exists()
    cfg = _compose("train", [*TRAIN, "model=crg", f"ckpt_path={file}"], tmp_path)
    with pytest.raises(ValueError, match=f"^ckpt_path: {re.escape(str(file))} .*{held}"):
        train(cfg)
    assert not marker.exists()
    from mvgnn.bench import _detector

    with pytest.raises(ValueError, match=f"^volumetric_detector: {re.escape(str(file))} .*{held}"):
        _detector(str(file))
    assert not marker.exists()


@contextlib.contextmanager
def _deadline(seconds: float):
    """Fails the test instead of hanging it (a FIFO opened for reading waits for a writer)."""

    def expired(*_):
        raise TimeoutError(f"still running after {seconds} s")

    previous = signal.signal(signal.SIGALRM, expired)
    signal.setitimer(signal.ITIMER_REAL, seconds)
    try:
        yield
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, previous)


def _bad_file(kind: str, tmp_path: Path) -> tuple[str, str]:
    """A path of the kind asked for, and what the refusal says of it."""
    mmg = checkpoint_path("mmg").read_bytes()
    path = tmp_path / f"{kind}.ckpt"
    if kind == "truncated":
        path.write_bytes(mmg[: len(mmg) // 2])
        return str(path), r"is not a checkpoint \(a torch archive cut short or damaged: \w"
    if kind == "empty":
        path.write_bytes(b"")
        return str(path), r"is not a checkpoint \(an empty file\)"
    if kind == "random":
        path.write_bytes(os.urandom(4096))
        return str(path), r"is not a checkpoint \("
    if kind == "json":
        path.write_text('{"state_dict": {}, "hyper_parameters": {}}')
        return str(path), r"is not a checkpoint \(not a file torch.save wrote"
    if kind == "bare_weights":
        torch.save(MMGModule().state_dict(), path)
        return str(path), r"is not a checkpoint \(bare weights \(a state dict\) without"
    if kind == "folder":
        path.mkdir()
        return str(path), "is a folder, not a checkpoint file"
    if kind == "fifo":
        os.mkfifo(path)
        return str(path), r"is a FIFO \(named pipe\), not a checkpoint file"
    if kind == "device":
        return "/dev/zero", "is a device, not a checkpoint file"
    if kind == "missing":
        return str(path), "no such file$"
    if kind == "another_module":
        return str(checkpoint_path("mmg")), "holds an MMGModule, expected a PRGModule"
    raise AssertionError(kind)


BAD = ["truncated", "empty", "random", "json", "bare_weights", "folder", "fifo", "device",
       "missing", "another_module"]  # fmt: skip


@pytest.mark.parametrize("kind", BAD)
def test_a_bad_checkpoint_file_is_named_with_its_key(kind, tmp_path):
    path, says = _bad_file(kind, tmp_path)
    with (
        _deadline(20),
        pytest.raises(ValueError, match=f"^prg_checkpoint: {re.escape(path)}(: | ){says}"),
    ):
        build_pipeline({"matcher": "epipolar", "threshold": 0.5, "prg_checkpoint": path})


@pytest.mark.parametrize("kind", ["fifo", "device", "truncated", "another_module"])
def test_a_bad_resume_checkpoint_is_refused_before_lightning(kind, tmp_path):
    path, says = _bad_file(kind, tmp_path)
    says = says.replace("expected a PRGModule", "expected a CRGModule")
    with (
        _deadline(20),
        pytest.raises(ValueError, match=f"^ckpt_path: {re.escape(path)}(: | ){says}"),
    ):
        resume_checkpoint(path, CRGModule)


def test_a_checkpoint_over_the_size_limit_is_refused_unread(tmp_path, monkeypatch):
    import mvgnn.checkpoints

    monkeypatch.setattr(mvgnn.checkpoints, "MAX_BYTES", 1000)
    size = checkpoint_path("prg").stat().st_size
    with pytest.raises(ValueError, match=f"prg_checkpoint: .*prg.ckpt is {size} bytes, over "):
        load_module("shipped", PRGModule, "prg_checkpoint", shipped_default="prg")


def test_the_recorded_class_wins_over_the_hyperparameters(tmp_path):
    checkpoint = torch.load(checkpoint_path("crg"), weights_only=True)
    checkpoint[MODULE_KEY] = "mvgnn.models.mmg.MMGModule"
    torch.save(checkpoint, tmp_path / "x.ckpt")
    with pytest.raises(ValueError, match=r"x\.ckpt holds an MMGModule, expected a CRGModule$"):
        load_module(tmp_path / "x.ckpt", CRGModule, "refiner_checkpoint")
    # The MLP-Baseline is CRG's system with another net: either refiner name loads it.
    pipeline = build_pipeline({"matcher": "epipolar", "threshold": 0.5, "refiner": "crg",
                               "refiner_checkpoint": "shipped:mlp_baseline"})  # fmt: skip
    assert type(pipeline.refiner.net).__name__ == "MLPBaselineNet"


def test_weights_that_do_not_fit_name_the_file(tmp_path):
    checkpoint = torch.load(checkpoint_path("prg"), weights_only=True)
    checkpoint["hyper_parameters"]["net"]["hidden_channels"] = 8
    torch.save(checkpoint, tmp_path / "narrow.ckpt")
    with pytest.raises(ValueError, match=r"prg_checkpoint: .*narrow.ckpt does not fit a PRGModule"):
        load_module(tmp_path / "narrow.ckpt", PRGModule, "prg_checkpoint")


# --- what loads --------------------------------------------------------------------------------


def test_every_shipped_checkpoint_loads_as_lightning_loads_it():
    assert set(SHIPPED_CLASSES) == set(SHIPPED_CHECKPOINTS) and SAFE_GLOBALS == ()
    for name, cls in SHIPPED_CLASSES.items():
        ours = load_module(f"shipped:{name}", cls, name)
        saved: dict = {}
        record_module(ours, saved)  # the name a save records is the one a load tells
        assert module_class(read_checkpoint(f"shipped:{name}", name)) == saved[MODULE_KEY], name
        theirs = cls.load_from_checkpoint(checkpoint_path(name), map_location="cpu")
        assert type(ours) is cls and ours.training == theirs.training
        assert dict(ours.hparams) == dict(theirs.hparams), name
        mine, lightning = ours.state_dict(), theirs.state_dict()
        assert list(mine) == list(lightning), name
        for key, value in mine.items():
            assert value.dtype == lightning[key].dtype and torch.equal(value, lightning[key])


def test_the_shipped_chains_load_through_the_one_door(monkeypatch):
    import mvgnn.checkpoints
    from mvgnn.pipeline import default_settings

    loaded = []
    real = mvgnn.checkpoints.load_module

    def spy(value, expected_class, key, **kwargs):
        loaded.append(key)
        return real(value, expected_class, key, **kwargs)

    monkeypatch.setattr("mvgnn.pipeline.build.load_module", spy)
    settings = {**default_settings(), "threshold": 0.5, "torch_threads": None}
    pipeline = build_pipeline(settings)
    assert sorted(loaded) == ["mmg_checkpoint", "prg_checkpoint", "refiner_checkpoint"]
    assert pipeline.prg is not None and pipeline.refiner is not None


@pytest.fixture(scope="module")
def trained(tmp_path_factory):
    """The checkpoints of a one-epoch mvgnn-train run of the CRG: ``last.ckpt`` and the
    uninterrupted two-epoch run's metrics to resume towards."""
    from mvgnn.train import train

    root = tmp_path_factory.mktemp("trained")
    runs = {}
    for name, epochs in (("one", 1), ("two", 2)):
        cfg = _compose("train", [*TRAIN, "model=crg", f"trainer.max_epochs={epochs}"], root)
        with open_dict(cfg):
            cfg.paths.output_dir = str(root / name)
            cfg.trainer.default_root_dir = str(root / name)
            for callback in ("model_checkpoint", "latest"):
                cfg.callbacks[callback].dirpath = str(root / name / "checkpoints")
        runs[name] = (cfg, train(cfg))
    return root, runs


def test_a_training_checkpoint_records_its_class_and_needs_no_allow_list(trained):
    root, _ = trained
    last = root / "one" / "checkpoints" / "last.ckpt"
    checkpoint = torch.load(last, weights_only=True)  # nothing beyond torch's own safe types
    assert checkpoint[MODULE_KEY] == "mvgnn.models.crg.CRGModule"
    assert "RandomStateCheckpoint" in checkpoint["callbacks"]
    with pytest.raises(ValueError, match=r"prg_checkpoint: .*last.ckpt holds a CRGModule, exp"):
        load_module(last, PRGModule, "prg_checkpoint")
    with pytest.raises(ValueError, match=r"ckpt_path: .*last.ckpt holds a CRGModule, expected an"):
        resume_checkpoint(last, MMGModule)
    assert type(load_module(last, CRGModule, "refiner_checkpoint")) is CRGModule


def test_a_resume_reads_only_weights_and_ends_as_the_uninterrupted_run(trained, monkeypatch):
    from mvgnn.train import train

    root, runs = trained
    last = root / "one" / "checkpoints" / "last.ckpt"
    calls = []
    real = torch.load

    def spy(source, *args, **kwargs):
        calls.append((isinstance(source, io.BytesIO), kwargs.get("weights_only")))
        return real(source, *args, **kwargs)

    monkeypatch.setattr(torch, "load", spy)
    cfg, _ = runs["one"]
    with open_dict(cfg):
        cfg.trainer.max_epochs = 2
        cfg.ckpt_path = os.path.relpath(last)  # relative: Lightning gets the checked file
    resumed = train(cfg)
    # Ours (from the bytes read once), then Lightning's resume (the file): weights only.
    assert [ours for ours, _ in calls] == [True, False], calls
    assert all(weights_only is True for _, weights_only in calls), calls
    assert resumed == runs["two"][1]  # bit for bit
    assert torch.load(last, weights_only=True)["epoch"] == 1  # it went on in its own folder


# --- the shipped checkpoints, converted to injected networks ------------------------------------

# experiments/convert_checkpoints.py's probe (a seeded input through each network) computed
# with the code the files were saved with, before their conversion: the first three finite
# outputs and the sum of them all. The script checked the converted modules bit for bit.
PROBED_BEFORE_CONVERSION = {
    "crg": ([-59.09126663208008, -44.10111999511719, -58.14956283569336], -289.7614450454712),
    "crg_fused": ([-17.503355026245117, -21.573041915893555, -8.48595905303955],
                  -113.5996527671814),
    "crg_fused_seeds": ([-24.16214370727539, -39.230098724365234, -37.5120964050293],
                        -285.43502044677734),
    "mlp_baseline": ([-22.722576141357422, -19.84279441833496, -14.024584770202637],
                     -92.51931607723236),
    "mmg": ([-5.981517791748047, -34.19216537475586, -36.907020568847656], -616.6916968673468),
    "mmg_long": ([-34.43048095703125, -42.246917724609375, -13.274696350097656],
                 -940.2817039489746),
    "prg": ([-43.24932861328125, 6.81898307800293, 6.820176124572754], -1108.045945059508),
    "prg_heatmap_fusion": ([-0.04128918796777725, 0.1435116082429886, 3.165876626968384],
                           -81.19162216968834),
    "prg_volumetric": ([0.48642903566360474, 0.7886896729469299, 1.5730451345443726],
                       -30.40622141957283),
    "volumetric": ([-1.5479133129119873, -3.5050458908081055, -2.5023486614227295],
                   6059.2467911219865),
    "volumetric_detector": ([0.02546619065105915, 0.034711334854364395, 0.035363707691431046],
                            3.930340099730529),
}  # fmt: skip


def _convert_script():
    import importlib.util

    path = Path(__file__).resolve().parents[1] / "experiments" / "convert_checkpoints.py"
    spec = importlib.util.spec_from_file_location("convert_checkpoints", path)
    script = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(script)
    return script


def test_every_shipped_checkpoint_holds_its_net_config_and_loads_with_nothing_passed():
    from hydra.utils import get_class

    assert sorted(PROBED_BEFORE_CONVERSION) == sorted(SHIPPED_CLASSES)
    for name, cls in SHIPPED_CLASSES.items():
        checkpoint = read_checkpoint(f"shipped:{name}", "checkpoint")  # weights_only
        hparams = checkpoint["hyper_parameters"]
        assert checkpoint[MODULE_KEY].rsplit(".", 1)[-1] == cls.__name__, name
        net = hparams["net"]
        assert set(net) >= {"_target_"} and "hidden_channels" not in hparams, name
        module = cls.load_from_checkpoint(checkpoint_path(name), weights_only=True)
        assert isinstance(module.net, get_class(net["_target_"])), name
        assert sorted(module.state_dict()) == sorted(checkpoint["state_dict"]), name


@pytest.mark.parametrize("name", sorted(PROBED_BEFORE_CONVERSION))
def test_converted_shipped_modules_compute_what_they_did_before(name):
    script = _convert_script()
    module = SHIPPED_CLASSES[name].load_from_checkpoint(checkpoint_path(name)).eval()
    values = script.probe(module)
    finite = values[torch.isfinite(values)]
    first, total = PROBED_BEFORE_CONVERSION[name]
    torch.testing.assert_close(finite[:3], torch.tensor(first), rtol=1e-6, atol=1e-6)
    assert float(finite.double().sum()) == pytest.approx(total, rel=1e-6, abs=1e-5)


def test_the_conversion_moves_the_network_keys_into_net():
    from mvgnn import legacy_checkpoints as script

    old = {"hidden_channels": 24, "prior_features": False, "camera_features": True,
           "initial_estimator": {"name": "triangulation"}}  # fmt: skip
    new = script.converted_hparams("mvgnn.models.prg.PRGModule", old)
    assert new == {"initial_estimator": {"name": "triangulation"}, "net": {
        "_target_": "mvgnn.models.prg.PRGNet", "hidden_channels": 24, "prior_embed": 0,
        "camera_embed": 16}}  # fmt: skip
    epi = script.converted_hparams("mvgnn.models.mmg.MMGModule", {"matcher": "epipolar"})
    assert epi == {"matcher": "epipolar", "net": None}


def test_a_baseline_matcher_builds_no_network_and_loads_an_old_file_with_one(tmp_path):
    epi = MMGModule(matcher="epipolar")
    assert epi.net is None and epi.hparams.net is None and not list(epi.parameters())
    checkpoint = torch.load(checkpoint_path("mmg"), weights_only=True)
    checkpoint["hyper_parameters"]["matcher"] = "ground_truth"
    torch.save(checkpoint, tmp_path / "gt.ckpt")  # a baseline saved with the network's weights
    with pytest.warns(UserWarning, match="no parameters"):  # Lightning's, for a weightless module
        oracle = load_module(tmp_path / "gt.ckpt", MMGModule, "mmg_checkpoint")
    assert oracle.net is None and oracle.hparams.matcher == "ground_truth"
