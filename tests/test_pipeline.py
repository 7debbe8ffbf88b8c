"""The pose pipeline and its scoring: stages chained, PRG optional, oracle rows, mappings."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch

from mvgnn.data.datamodules import SyntheticDataModule
from mvgnn.evaluation import pose_metrics
from mvgnn.models.estimators import GroundTruthPoseEstimator
from mvgnn.models.initial_pose import InitialPoses, TriangulationPoseEstimator
from mvgnn.models.mmg import MMGModule
from mvgnn.models.prg import PRGModule
from mvgnn.pipeline import PosePipeline
from mvgnn.skeletons import mid_hip

CONF = Path(__file__).resolve().parents[1] / "conf"

SMALL = dict(descriptor_radii_px=(16.0,), descriptor_directions=4,
             net={"hidden_channels": 16, "visual_embed": 16, "head_hidden": 16})  # fmt: skip


@pytest.fixture(autouse=True)
def _cache(tmp_path, monkeypatch):
    """Chosen thresholds go to the test's own folder, never the user's cache."""
    monkeypatch.setenv("MVGNN_CACHE", str(tmp_path / "cache"))


@pytest.fixture(scope="module")
def frames():
    dm = SyntheticDataModule(
        "shelf", noise="generic", sampler={"max_people": 3}, train_size=2, val_size=2,
        test_size=4,
    )  # fmt: skip
    dataset = dm.dataset("test")
    return [dataset.frame(i) for i in range(4)]


class _Shifted:
    """An estimator 30 mm off the ground truth on every joint, one joint missing."""

    def __call__(self, frame, centres):
        out = GroundTruthPoseEstimator()(frame, centres)
        poses = out.poses + 30.0
        poses[:, 1] = float("nan")
        return InitialPoses(poses, out.confidence)


def test_oracle_chain_scores_perfectly(frames):
    pipeline = PosePipeline(MMGModule(matcher="ground_truth"), GroundTruthPoseEstimator())
    result = pose_metrics(frames, pipeline)
    m = result.metrics
    # Centres triangulated from noisy 2D candidates still find each person's exact pose:
    # whoever is localised is exact, so AP does not grow with the threshold.
    assert m["pose/MPJPE"] == pytest.approx(0.0, abs=1e-6)
    assert m["pose/AP@25"] == pytest.approx(m["pose/AP@150"]) and m["pose/AP@25"] > 50.0
    assert m["ms_per_frame"] > 0 and "ms/localise" in m and "ms/initial_poses" in m
    assert [p.frame for p in result.predictions] == [f.index for f in frames]
    assert result.pcp is None  # not Shelf-14 ground truth


def test_prg_stage_initial_and_final_are_both_scored(frames):
    prg = PRGModule(**SMALL).eval()  # offsets start at zero: the filled initial pose
    pipeline = PosePipeline(MMGModule(matcher="ground_truth"), _Shifted(), prg=prg)
    m = pose_metrics(frames, pipeline, oracle_centres=True).metrics
    assert m["pose/MPJPE"] == pytest.approx(m["initial/MPJPE"], rel=1e-6)
    assert np.isfinite(m["initial/MPJPE"]) and m["initial/MPJPE"] > 30.0  # the filled joint
    assert "ms/prg" in m
    # Without PRG the missing joint starts from the same template, flagged, confidence 0.
    bare = PosePipeline(None, _Shifted())
    m_bare = pose_metrics(frames, bare, oracle_centres=True).metrics
    assert m_bare["pose/MPJPE"] == pytest.approx(m["initial/MPJPE"], rel=1e-6)
    frame = frames[0]
    out = bare.poses_at(frame, mid_hip(frame.poses, frame.pose_joints))
    assert (
        out.poses.isfinite().all()
        and out.missing[:, 1].all()
        and out.missing.sum() == len(out.missing)
    )
    assert (out.joint_confidence[:, 1] == 0).all()


def test_without_prg_a_joint_that_one_view_sees_is_put_on_its_ray():
    from mvgnn.data.synthetic import visible_in_views
    from mvgnn.geometry import project
    from tests.models.test_initial_pose import _parsed, _separated

    pipeline = PosePipeline(None, TriangulationPoseEstimator())
    single = 0
    for frame in _separated(3, 33):
        frame = _parsed(frame)
        truth = frame.poses.double()
        out = pipeline.poses_at(frame, truth[:, 2])
        seen = visible_in_views(truth.reshape(-1, 3), frame.cameras).view(-1, *truth.shape[:2])
        once = seen.sum(0) == 1
        assert out.missing[once].all()  # still flagged: placed, not triangulated
        for p, j in torch.nonzero(once).tolist():
            view = int(seen[:, p, j].nonzero())
            cam = frame.cameras[view]
            pixel = project(out.poses[p, j].to(cam.dtype)[None], cam)
            gap = (pixel - project(truth[p, j].to(cam.dtype)[None], cam)).norm()
            assert gap < 0.5  # px: where that view sees it
            single += 1
    assert single > 0


def test_person_threshold_drops_people_and_their_centres(frames):
    frame = frames[0]
    strict = PRGModule(person_threshold=1.01, **SMALL).eval()
    pipeline = PosePipeline(None, TriangulationPoseEstimator(), prg=strict)
    truth = mid_hip(frame.poses, frame.pose_joints)
    out = pipeline.poses_at(frame, truth)
    assert out.poses.shape[0] == out.centres.shape[0] == out.scores.shape[0] == 0
    relaxed = PRGModule(person_threshold=0.0, **SMALL).eval()
    out = PosePipeline(None, TriangulationPoseEstimator(), prg=relaxed).poses_at(frame, truth)
    assert out.poses.shape == (frame.num_people, 15, 3)
    assert ((out.scores > 0) & (out.scores <= 1)).all()


def test_other_ground_truth_joints_need_a_mapping(frames):
    from dataclasses import replace

    frame = frames[0]
    shelf = replace(frame, poses=frame.poses[:, :14], pose_joints="shelf14")
    pipeline = PosePipeline(MMGModule(matcher="epipolar"), TriangulationPoseEstimator())
    with pytest.raises(ValueError, match="give the mapping"):
        pose_metrics([shelf], pipeline)
    result = pose_metrics([shelf], pipeline, mapping="canonical15_to_shelf14_4da")
    assert result.pcp is not None and "pcp/average" in result.metrics
    assert all(p.poses.shape[1:] == (14, 3) for p in result.predictions)


def test_the_shipped_chain_runs_on_a_frame_of_another_view_count(frames):
    pipeline = PosePipeline.shipped("mmg")
    assert pipeline.refiner is not None and pipeline.prg is not None
    assert pipeline.matcher.hparams.matcher == "learned"
    out = pipeline(frames[0].subset_views([0, 1, 3]))
    assert out.poses.shape[1:] == (15, 3) and out.poses.isfinite().all()
    assert set(out.milliseconds) == {
        "evidence",
        "localise",
        "refine_centres",
        "initial_poses",
        "prg",
    }
    bare = PosePipeline.shipped("epipolar", prg=False)
    assert bare.refiner is None and bare.prg is None
    with pytest.raises(ValueError, match="is not mmg or epipolar"):
        PosePipeline.shipped("magic")


def test_the_evidence_features_are_built_once_a_frame_and_shared(frames, monkeypatch):
    import mvgnn.models.descriptors as descriptors
    import mvgnn.pipeline.chain as chain_module

    pipeline = PosePipeline.shipped(compile=False)  # the default chain, eagerly
    frame = frames[1]
    alone = pipeline.matcher.localise(frame)  # each stage builds its own features
    refined = pipeline.refiner.refine(frame, alone)
    initial = pipeline.estimator(frame, refined.centres)
    prg = pipeline.prg.refine(frame, refined.centres, initial, drop_unsure=False)
    built = []

    def counted(f):
        built.append(f)
        return descriptors.frame_features(f)

    readers = ("mmg", "crg.module", "crg.inputs", "prg.graphs")
    for module in (f"mvgnn.models.{name}" for name in readers):
        monkeypatch.setattr(f"{module}.frame_features", counted)
    monkeypatch.setattr(chain_module, "frame_features", counted)
    out = pipeline(frame)
    assert built == [frame]
    torch.testing.assert_close(out.centres, refined.centres.to(out.centres))
    keep = pipeline.prg.confident(prg.person_confidence)
    torch.testing.assert_close(out.poses, prg.poses[keep].to(out.poses))


def test_the_three_line_api_on_a_users_files(tmp_path):
    import mvgnn
    from mvgnn.data.datamodules import SyntheticDataModule
    from mvgnn.data.readers import load_shipped_rig, write_detections, write_rig_yaml
    from mvgnn.data.user_frames import frames_to_detections

    scenes = SyntheticDataModule("shelf", test_size=2).dataset("test")
    truth = [scenes.frame(i) for i in range(2)]
    write_detections(tmp_path / "detections.json", frames_to_detections(truth))
    write_rig_yaml(load_shipped_rig("shelf"), tmp_path / "rig.yaml")

    frames = mvgnn.load_user_frames(tmp_path / "rig.yaml", tmp_path / "detections.json")
    pipeline = mvgnn.PosePipeline.shipped("epipolar", rig=frames[0])
    found = [pipeline(frame) for frame in frames]

    assert 0.1 <= pipeline.matcher.hparams.threshold <= 0.9  # chosen on scenes of the rig
    for out, frame in zip(found, truth):
        assert out.poses.shape[1:] == (15, 3) and torch.isfinite(out.poses).all()
        # People of the scene are found where they stand (synthetic scenes are hard: 1-5
        # people among false detections; experiments/results/table3_sweep.md for the rates).
        roots = out.poses[:, 2]
        nearest = torch.cdist(frame.poses[:, 2].to(roots.dtype), roots).min(1).values
        assert (nearest < 300).sum() >= 2


def test_device_setting_moves_only_the_networks(frames):
    from mvgnn.pipeline import build_pipeline

    settings = {"matcher": "learned", "mmg_checkpoint": "shipped", "refiner_checkpoint":
                "shipped", "prg_checkpoint": "shipped", "device": "cpu"}  # fmt: skip
    pipeline = build_pipeline(settings)
    assert len(pipeline.modules()) == 3  # MMG, CRG, PRG; triangulation is no network
    assert all(p.device.type == "cpu" for m in pipeline.modules() for p in m.parameters())
    out = pipeline(frames[0])
    assert out.poses.device.type == "cpu" and out.poses.dtype == frames[0].cameras.dtype
    for bad, message in [
        ("gpu9", "device: 'gpu9' is not a torch device"),
        ("meta", "device: 'meta' is not supported"),
    ]:
        with pytest.raises(ValueError, match=message):
            build_pipeline({**settings, "device": bad})
    if not torch.cuda.is_available():
        with pytest.raises(ValueError, match="device: 'cuda', but this machine has no CUDA"):
            build_pipeline({**settings, "device": "cuda"})


def test_a_module_on_another_device_gets_a_moved_copy_of_the_graph(frames):
    # PyG's Data.to moves in place; the callers keep the CPU graph, so it must not change.
    # The meta device stands in for a GPU here: it has no data, only devices and shapes.
    mmg = MMGModule()
    graph = mmg.build_graph(frames[0])
    assert mmg.on_module_device(graph) is graph  # already there: no copy
    mmg.to("meta")
    moved = mmg.on_module_device(graph)
    assert moved.pixel.device.type == "meta" and graph.pixel.device.type == "cpu"
    assert mmg.on_module_device(graph.pixel).device.type == "meta"


@pytest.mark.parametrize(
    "name", sorted(p.stem for p in (CONF / "pipeline").glob("*.yaml")), ids=str
)
def test_every_pipeline_config_composes_and_builds(frames, name):
    from hydra import compose, initialize_config_module

    from mvgnn.pipeline import build_pipeline, pipeline_settings

    with initialize_config_module(config_module="mvgnn.conf", version_base="1.3"):
        cfg = compose("eval", overrides=[f"pipeline={name}", "threshold=0.5"])
    assert isinstance(cfg.compile, bool)
    # Eager here (compiling costs 10-40 s a chain; the slow test below compiles one).
    pipeline = build_pipeline({**pipeline_settings(cfg), "compile": False})
    centres, scores, _ = pipeline.centres(frames[0])
    assert centres.shape[1] == 3 and scores.shape == centres.shape[:1]
    if cfg.refiner_checkpoint:  # the pipeline's search overrides reach the refiner
        for key, value in cfg.search.items():
            if value is not None:
                assert pipeline.refiner.search_settings.to_dict()[key] == value


def _realtime_seeded(**overrides):
    from hydra import compose, initialize_config_module

    from mvgnn.pipeline import build_pipeline, pipeline_settings

    with initialize_config_module(config_module="mvgnn.conf", version_base="1.3"):
        cfg = compose("eval", overrides=["pipeline=realtime_seeded", "threshold=0.5"])
    return build_pipeline({**pipeline_settings(cfg), **overrides})


def test_compile_needs_a_bool_and_a_compiler(monkeypatch):
    import mvgnn.models.crg.module as crg

    with pytest.raises(ValueError, match="compile: 'yes' is not true or false"):
        _realtime_seeded(compile="yes")
    monkeypatch.setattr(crg, "_cpp_compiler", lambda: None)
    with pytest.warns(RuntimeWarning, match="needs a C\\+\\+ compiler.*scores eagerly"):
        pipeline = _realtime_seeded(compile=True)
    assert pipeline.refiner._compiled_dense is None


@pytest.mark.slow
def test_compiled_crg_finds_the_eager_centres_and_counts_the_same_flops(frames):
    from mvgnn.bench.timing import _flops

    eager, compiled = _realtime_seeded(compile=False), _realtime_seeded(compile=True)
    assert eager.refiner._compiled_dense is None
    assert compiled.refiner._compiled_dense is not None
    found = 0
    for frame in frames:
        (a, sa, _), (b, sb, _) = eager.centres(frame), compiled.centres(frame)
        assert a.shape == b.shape
        torch.testing.assert_close(b, a, rtol=0, atol=1e-2)  # mm
        torch.testing.assert_close(sb, sa, rtol=0, atol=1e-4)
        found += a.shape[0]
    assert found > 0
    # The FLOP counter runs the compiled scorer eagerly. It counts products: the same
    # network's, without the eager reads' [V, 16 Kmax, 4] x [V, 4, N] products (the compiled
    # kernel's exponents are element-wise).
    counted, eager_count = (
        _flops(lambda: compiled.centres(frames[0])),
        _flops(lambda: eager.centres(frames[0])),
    )
    assert 0 < counted < eager_count
    frame = max(frames, key=lambda f: eager.centres(f)[0].shape[0])
    torch.testing.assert_close(compiled.centres(frame)[0], eager.centres(frame)[0], rtol=0,
                               atol=1e-2)  # fmt: skip


# --- the clustering threshold, cached on disk ---------------------------------------------

EPI = {"matcher": "epipolar", "threshold": "auto", "estimator": None}


def _counted(monkeypatch) -> tuple[list, list]:
    """Counts the threshold choices and the scenes made (both cost what the cache saves)."""
    from mvgnn.pipeline import ValidationScenes

    chosen, made = [], []
    choose, scenes = MMGModule.choose_threshold, ValidationScenes.__call__

    def counted_choose(self, frames, *args, **kwargs):
        chosen.append(len(frames))
        return choose(self, frames, *args, **kwargs)

    def counted_scenes(self):
        made.append(self.num_scenes)
        return scenes(self)

    monkeypatch.setattr(MMGModule, "choose_threshold", counted_choose)
    monkeypatch.setattr(ValidationScenes, "__call__", counted_scenes)
    return chosen, made


def _rig_scenes(frame, **kwargs):
    from mvgnn.pipeline import ValidationScenes

    return ValidationScenes.of_rig(frame, **{"num_scenes": 4, **kwargs})


def _entries(tmp_path) -> list[Path]:
    return sorted((tmp_path / "cache" / "thresholds").glob("*"))


def test_the_chosen_threshold_is_cached_and_read_back(frames, monkeypatch, tmp_path):
    import json
    import time

    from mvgnn.pipeline import build_pipeline

    chosen, made = _counted(monkeypatch)
    first = build_pipeline(EPI, validation_frames=_rig_scenes(frames[0]))
    assert chosen == [4] and made == [4]
    (entry,) = _entries(tmp_path)
    assert json.loads(entry.read_text())["threshold"] == first.matcher.hparams.threshold
    start = time.perf_counter()
    again = build_pipeline(EPI, validation_frames=_rig_scenes(frames[0]))
    assert time.perf_counter() - start < 1.0
    assert chosen == [4] and made == [4]  # neither chosen again nor the scenes made
    assert again.matcher.hparams.threshold == first.matcher.hparams.threshold
    # The cached value is the one a fresh choice gives.
    monkeypatch.setenv("MVGNN_CACHE", "off")
    fresh = build_pipeline(EPI, validation_frames=_rig_scenes(frames[0]))
    assert chosen == [4, 4] and fresh.matcher.hparams.threshold == first.matcher.hparams.threshold
    build_pipeline(EPI, validation_frames=_rig_scenes(frames[0]))
    assert chosen == [4, 4, 4] and len(_entries(tmp_path)) == 1  # off: not read, not written


def test_the_cache_key_holds_what_the_threshold_depends_on(frames, monkeypatch, tmp_path):
    import shutil
    from dataclasses import replace

    from mvgnn.assets import checkpoint_path
    from mvgnn.pipeline import build_pipeline

    chosen, _ = _counted(monkeypatch)
    frame = frames[0]
    cameras = frame.cameras
    moved = replace(frame, cameras=replace(cameras, t=cameras.t + torch.tensor([0.0, 0.0, 10.0])))
    other_space = replace(frame, space_size=frame.space_size * 0.9)
    variants = [
        _rig_scenes(frame),
        _rig_scenes(frame, seed=5),
        _rig_scenes(frame, num_scenes=5),
        _rig_scenes(moved),  # another rig: one camera translation differs
        _rig_scenes(other_space),
    ]
    for scenes in variants:
        build_pipeline(EPI, validation_frames=scenes)
    assert len(chosen) == len(variants) == len(_entries(tmp_path))
    learned = {**EPI, "matcher": "learned", "mmg_checkpoint": "shipped"}
    build_pipeline(learned, validation_frames=variants[0])
    build_pipeline({**learned, "mmg_checkpoint": "shipped:mmg_long"}, validation_frames=variants[0])
    assert len(chosen) == len(variants) + 2  # another matcher, another checkpoint
    # The checkpoint counts by its content, not its path.
    copy = shutil.copy(checkpoint_path("mmg"), tmp_path / "elsewhere.ckpt")
    build_pipeline({**learned, "mmg_checkpoint": str(copy)}, validation_frames=variants[0])
    assert len(chosen) == len(variants) + 2
    # A plain callable is keyed by its frames' content (making them, not choosing again).
    scenes = variants[0]()
    build_pipeline(EPI, validation_frames=lambda: scenes)
    build_pipeline(EPI, validation_frames=lambda: scenes)
    assert len(chosen) == len(variants) + 3


@pytest.mark.parametrize(
    "content", ["{not json", '{"threshold": 0.37}', '{"threshold": true}', "{}"]
)
def test_a_corrupt_cache_entry_is_ignored_with_a_warning_and_rewritten(
    frames, monkeypatch, tmp_path, content
):
    import json

    from mvgnn.pipeline import build_pipeline

    first = build_pipeline(EPI, validation_frames=_rig_scenes(frames[0]))
    (entry,) = _entries(tmp_path)
    entry.write_text(content)
    chosen, _ = _counted(monkeypatch)
    with pytest.warns(RuntimeWarning, match="threshold cache: .* is corrupt"):
        again = build_pipeline(EPI, validation_frames=_rig_scenes(frames[0]))
    assert chosen == [4] and again.matcher.hparams.threshold == first.matcher.hparams.threshold
    assert json.loads(entry.read_text())["threshold"] == first.matcher.hparams.threshold


def test_an_unwritable_cache_warns_and_leaves_no_part_written(frames, monkeypatch, tmp_path):
    import os

    from mvgnn.pipeline import build_pipeline

    def failing_replace(src, dst):
        raise OSError("disk full")

    monkeypatch.setattr(os, "replace", failing_replace)
    with pytest.warns(RuntimeWarning, match="cannot write .*disk full"):
        pipeline = build_pipeline(EPI, validation_frames=_rig_scenes(frames[0]))
    assert 0 < pipeline.matcher.hparams.threshold < 1
    assert _entries(tmp_path) == []  # the temporary file is gone, no entry half written
    monkeypatch.undo()
    blocked = tmp_path / "a_file"
    blocked.write_text("")
    monkeypatch.setenv("MVGNN_CACHE", str(blocked))
    with pytest.warns(RuntimeWarning, match="threshold cache: cannot write"):
        build_pipeline(EPI, validation_frames=_rig_scenes(frames[0]))


def test_the_cache_folder_follows_the_environment(monkeypatch, tmp_path):
    from mvgnn.pipeline import threshold_cache_dir

    monkeypatch.setenv("MVGNN_CACHE", str(tmp_path / "mine"))
    assert threshold_cache_dir() == tmp_path / "mine"
    monkeypatch.setenv("MVGNN_CACHE", "OFF")
    assert threshold_cache_dir() is None
    monkeypatch.delenv("MVGNN_CACHE")
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    assert threshold_cache_dir() == tmp_path / "xdg" / "mvgnn"
    monkeypatch.delenv("XDG_CACHE_HOME")
    monkeypatch.setenv("HOME", str(tmp_path / "home"))
    assert threshold_cache_dir() == tmp_path / "home" / ".cache" / "mvgnn"


# --- compile: eager after one warning where it cannot work --------------------------------


def _runtime_warnings(record) -> list[str]:
    return [str(w.message) for w in record if issubclass(w.category, RuntimeWarning)]


def _assert_same_centres(pipeline, eager, frames):
    for frame in frames:
        (a, sa, _), (b, sb, _) = eager.centres(frame), pipeline.centres(frame)
        torch.testing.assert_close(b, a, rtol=0, atol=0)
        torch.testing.assert_close(sb, sa, rtol=0, atol=0)


def test_without_a_compiler_the_chain_runs_eagerly_after_one_warning(frames, monkeypatch):
    import warnings

    import mvgnn.models.crg.module as crg

    eager = _realtime_seeded(compile=False)
    monkeypatch.setattr(crg, "_cpp_compiler", lambda: None)
    with warnings.catch_warnings(record=True) as record:
        warnings.simplefilter("always")
        pipeline = _realtime_seeded(compile=True)
        _assert_same_centres(pipeline, eager, frames[:2])
        out = pipeline(frames[0])
    (message,) = _runtime_warnings(record)
    assert "needs a C++ compiler" in message and "scores eagerly" in message
    torch.testing.assert_close(out.poses, eager(frames[0]).poses, rtol=0, atol=0)


def _failing_compile(monkeypatch, *, at: str):
    """``torch.compile`` that raises when called (``at="compile"``: a platform dynamo does
    not run on) or whose compiled function raises at its first call (``at="call"``: what
    inductor does without a working compiler), for the network and the evidence reads."""
    import mvgnn.data.heatmaps.analytic as analytic

    def compiled(*args, **kwargs):
        raise RuntimeError("inductor: C++ compile error\nmore lines")

    def fake_compile(fn, *args, **kwargs):
        if at == "compile":
            raise RuntimeError("Dynamo is not supported on this platform")
        return compiled

    monkeypatch.setattr(torch, "compile", fake_compile)
    monkeypatch.setattr(analytic, "_COMPILED_READS", None)  # rebuilt with the fake


def test_a_compile_that_raises_at_the_first_frame_falls_back_once(frames, monkeypatch):
    import warnings

    eager = _realtime_seeded(compile=False)
    _failing_compile(monkeypatch, at="call")
    pipeline = _realtime_seeded(compile=True)
    assert pipeline.refiner._compiled_dense is not None
    with warnings.catch_warnings(record=True) as record:
        warnings.simplefilter("always")
        _assert_same_centres(pipeline, eager, frames[:3])
        out = pipeline(frames[0])
    (message,) = _runtime_warnings(record)
    assert "torch.compile failed (RuntimeError: inductor: C++ compile error)" in message
    assert pipeline.refiner._compiled_dense is None
    torch.testing.assert_close(out.poses, eager(frames[0]).poses, rtol=0, atol=0)


def test_a_compile_that_raises_at_once_falls_back_once(frames, monkeypatch):
    import warnings

    _failing_compile(monkeypatch, at="compile")
    with warnings.catch_warnings(record=True) as record:
        warnings.simplefilter("always")
        pipeline = _realtime_seeded(compile=True)
        centres, _, _ = pipeline.centres(frames[0])
    (message,) = _runtime_warnings(record)
    assert "Dynamo is not supported" in message and pipeline.refiner._compiled_dense is None
    assert centres.shape[1] == 3


def test_a_fault_that_is_not_the_compiles_still_raises(frames, monkeypatch):
    _failing_compile(monkeypatch, at="call")
    pipeline = _realtime_seeded(compile=True)

    def broken(*args, **kwargs):
        raise ValueError("a bad query batch")

    monkeypatch.setattr(pipeline.refiner.net, "forward_dense", broken)
    with pytest.raises(ValueError, match="a bad query batch"):
        pipeline.centres(frames[0])
    assert pipeline.refiner._compiled_dense is not None  # not blamed on the compile


# --- threads and streams --------------------------------------------------------------------


class _ThreadSpy(GroundTruthPoseEstimator):
    """The ground-truth estimator, recording the intra-op thread count it runs with."""

    def __init__(self):
        self.seen = []

    def __call__(self, frame, centres):
        self.seen.append(torch.get_num_threads())
        return super().__call__(frame, centres)


@pytest.fixture
def two_threads():
    before = torch.get_num_threads()
    torch.set_num_threads(2)
    yield
    torch.set_num_threads(before)


def test_each_frame_runs_with_one_thread_and_the_callers_setting_comes_back(frames, two_threads):
    spy = _ThreadSpy()
    pipeline = PosePipeline(MMGModule(matcher="ground_truth"), spy)
    assert pipeline.torch_threads == 1  # the default
    pipeline(frames[0])
    pipeline.poses_at(frames[0], mid_hip(frames[0].poses, frames[0].pose_joints))
    assert spy.seen == [1, 1] and torch.get_num_threads() == 2
    between = [torch.get_num_threads() for _ in pipeline.stream(frames[:3])]
    assert spy.seen == [1] * 5 and between == [2, 2, 2]
    PosePipeline(MMGModule(matcher="ground_truth"), spy, torch_threads=None)(frames[0])
    assert spy.seen[-1] == 2  # None: the caller's

    def failing(frame, centres):
        assert torch.get_num_threads() == 1
        raise RuntimeError("estimator failed")

    with pytest.raises(RuntimeError, match="estimator failed"):
        PosePipeline(MMGModule(matcher="ground_truth"), failing)(frames[0])
    assert torch.get_num_threads() == 2  # restored on the way out too


def test_torch_threads_is_a_setting_and_a_bad_value_is_named(frames, two_threads):
    from mvgnn.pipeline import build_pipeline

    base = {"matcher": "ground_truth", "estimator": {"name": "ground_truth"}}
    assert build_pipeline(base).torch_threads == 1
    assert build_pipeline({**base, "torch_threads": None}).torch_threads is None
    assert build_pipeline({**base, "torch_threads": 2}).torch_threads == 2
    for bad in (0, "1", True, 1.5):
        with pytest.raises(ValueError, match=r"torch_threads: .* is not a thread count"):
            build_pipeline({**base, "torch_threads": bad})
        with pytest.raises(ValueError, match="torch_threads"):
            PosePipeline(None, None, torch_threads=bad)


def test_stream_yields_one_result_per_frame_as_the_frames_come(frames):
    pipeline = PosePipeline(MMGModule(matcher="ground_truth"), GroundTruthPoseEstimator())
    pulled = []

    def live():
        for frame in frames:
            pulled.append(frame.index)
            yield frame

    stream = pipeline.stream(live())
    assert pulled == []  # lazy: nothing before the first result is asked for
    first = next(stream)
    assert pulled == [frames[0].index]
    rest = list(stream)
    assert len(rest) == len(frames) - 1 and len(pulled) == len(frames)
    for out, frame in zip([first, *rest], frames, strict=True):
        torch.testing.assert_close(out.poses, pipeline(frame).poses)


# --- checkpoints.yaml of mvgnn-train stages=[...] -----------------------------------------


def _same_weights(module, name_or_path) -> bool:
    from mvgnn.assets import checkpoint_path

    path = name_or_path if Path(name_or_path).suffix == ".ckpt" else checkpoint_path(name_or_path)
    saved = torch.load(path, map_location="cpu", weights_only=False)["state_dict"]
    state = module.state_dict()
    return set(saved) == set(state) and all(torch.equal(saved[k], v) for k, v in state.items())


@pytest.fixture
def trained(tmp_path):
    """A checkpoints.yaml as mvgnn-train writes it, pointing at shipped modules (one by a
    path relative to the file's folder); the PRG is not the chains' default one."""
    import shutil

    import yaml

    from mvgnn.assets import checkpoint_path

    run = tmp_path / "run"
    (run / "crg_fused_seeds").mkdir(parents=True)
    shutil.copy(checkpoint_path("crg_fused_seeds"), run / "crg_fused_seeds" / "best.ckpt")
    entries = {
        "mmg": str(checkpoint_path("mmg")),
        "crg_fused_seeds": "crg_fused_seeds/best.ckpt",
        "prg": str(checkpoint_path("prg_heatmap_fusion")),
    }
    (run / "checkpoints.yaml").write_text(yaml.safe_dump(entries))
    return run / "checkpoints.yaml"


def test_a_checkpoints_file_puts_its_modules_into_the_chain(frames, trained):
    from mvgnn.pipeline import build_pipeline, preset_settings

    settings = {**preset_settings("epi_tri"), "threshold": 0.5, "checkpoints": str(trained)}
    pipeline = build_pipeline(settings)
    assert pipeline.matcher.hparams.matcher == "learned"  # the file's MMG, not Epi
    assert _same_weights(pipeline.matcher, "mmg")
    assert type(pipeline.refiner).__name__ == "CRGModule"  # crg_fused_seeds: a CRG
    assert _same_weights(pipeline.refiner, str(trained.parent / "crg_fused_seeds" / "best.ckpt"))
    assert _same_weights(pipeline.prg, "prg_heatmap_fusion")
    out = pipeline(frames[0])
    assert out.poses.shape[1:] == (15, 3) and "refine_centres" in out.milliseconds


def test_the_command_line_wins_over_the_checkpoints_file(trained):
    from hydra import compose, initialize_config_module

    from mvgnn.pipeline import pipeline_settings

    overrides = ["pipeline=epi_tri", f"checkpoints={trained}", "prg_checkpoint=shipped"]
    with initialize_config_module(config_module="mvgnn.conf", version_base="1.3"):
        told = compose("eval", overrides=overrides, return_hydra_config=True)
        unknown = compose("eval", overrides=overrides)  # no record of the command line
    settings = pipeline_settings(told)
    assert settings["prg_checkpoint"] == "shipped"  # given on the command line
    assert settings["matcher"] == "learned" and settings["mmg_checkpoint"].endswith("mmg.ckpt")
    assert settings["refiner_checkpoint"].endswith("best.ckpt") and settings["checkpoints"] is None
    assert pipeline_settings(unknown)["prg_checkpoint"].endswith("prg_heatmap_fusion.ckpt")
    kept = pipeline_settings(unknown, command_line=["matcher"])
    assert kept["matcher"] == "epipolar" and kept["mmg_checkpoint"].endswith("mmg.ckpt")


def test_every_stage_of_the_chain_maps_by_its_model_config(tmp_path):
    import yaml

    from mvgnn.assets import checkpoint_path
    from mvgnn.pipeline import build_pipeline, checkpoint_settings

    file = tmp_path / "checkpoints.yaml"
    entries = {"mlp_baseline": str(checkpoint_path("mlp_baseline")),
               "volumetric": str(checkpoint_path("volumetric"))}  # fmt: skip
    file.write_text(yaml.safe_dump(entries))
    # The MLP-Baseline is CRG's system (another net): a refiner of class CRGModule.
    assert checkpoint_settings(file) == {
        "refiner": "crg",
        "refiner_checkpoint": entries["mlp_baseline"],
        "estimator": {"name": "volumetric", "checkpoint": entries["volumetric"]},
    }
    pipeline = build_pipeline({"matcher": "epipolar", "threshold": 0.5, "checkpoints": str(file)})
    assert type(pipeline.refiner.net).__name__ == "MLPBaselineNet"
    assert _same_weights(pipeline.estimator.__self__, "volumetric")


@pytest.mark.parametrize(
    ("entries", "message"),
    [
        ({"mmg": "nowhere/best.ckpt"}, r"entry 'mmg': .*nowhere/best\.ckpt does not exist"),
        ({"magic": "x.ckpt"}, r"entry 'magic': no model config conf/model/magic\.yaml"),
        ({"prg": None}, r"entry 'prg': no checkpoint \(the stage wrote none\)"),
        ({"volumetric_detector": "SHIPPED:volumetric_detector"},
         r"entry 'volumetric_detector': a VolumetricPersonDetector is no stage of the chain"),
        ({"crg": "SHIPPED:crg", "mlp_baseline": "SHIPPED:mlp_baseline"},
         r"entry 'mlp_baseline': sets refiner as entry 'crg' does"),
        (["mmg", "crg"], "expected a mapping stage -> checkpoint path"),
        ("{unclosed", "not readable as YAML"),
        (None, "no such file"),
    ],
)  # fmt: skip
def test_a_bad_checkpoints_file_is_named_with_its_entry(tmp_path, entries, message):
    import re

    import yaml

    from mvgnn.assets import checkpoint_path
    from mvgnn.pipeline import build_pipeline

    file = tmp_path / "checkpoints.yaml"
    if isinstance(entries, str):
        file.write_text(entries)
    elif entries is not None:
        if isinstance(entries, dict):
            entries = {
                k: str(checkpoint_path(v[8:])) if v and v.startswith("SHIPPED:") else v
                for k, v in entries.items()
            }
        file.write_text(yaml.safe_dump(entries))
    with pytest.raises(ValueError, match=f"checkpoints: {re.escape(str(file))}: {message}"):
        build_pipeline({"matcher": "epipolar", "checkpoints": str(file)})
