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

SMALL = dict(descriptor_radii_px=(16.0,), descriptor_directions=4, hidden_channels=16,
             visual_embed=16, head_hidden=16)  # fmt: skip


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
    pipeline = PosePipeline.shipped()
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
    import mvgnn.pipeline as pipeline_module

    pipeline = PosePipeline.shipped()
    frame = frames[1]
    alone = pipeline.matcher.localize(frame)  # each stage builds its own features
    refined = pipeline.refiner.refine(frame, alone)
    initial = pipeline.estimator(frame, refined.centres)
    prg = pipeline.prg.refine(frame, refined.centres, initial, drop_unsure=False)
    built = []

    def counted(f):
        built.append(f)
        return descriptors.frame_features(f)

    for module in ("mvgnn.models.mmg", "mvgnn.models.crg", "mvgnn.models.prg"):
        monkeypatch.setattr(f"{module}.frame_features", counted)
    monkeypatch.setattr(pipeline_module, "frame_features", counted)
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
    from hydra import compose, initialize_config_dir

    from mvgnn.pipeline import build_pipeline, pipeline_settings

    with initialize_config_dir(config_dir=str(CONF), version_base="1.3"):
        cfg = compose("eval", overrides=[f"pipeline={name}", "threshold=0.5"])
    assert isinstance(cfg.compile, bool)
    # Eager here (compiling costs 10-40 s a chain; the slow test below compiles one).
    pipeline = build_pipeline({**pipeline_settings(cfg), "compile": False})
    centres, scores, _ = pipeline.centres(frames[0])
    assert centres.shape[1] == 3 and scores.shape == centres.shape[:1]
    if cfg.refiner_checkpoint:  # the pipeline's search overrides reach the refiner
        for key, value in cfg.search.items():
            if value is not None:
                assert pipeline.refiner.search_settings[key] == value


def _realtime_seeded(**overrides):
    from hydra import compose, initialize_config_dir

    from mvgnn.pipeline import build_pipeline, pipeline_settings

    with initialize_config_dir(config_dir=str(CONF), version_base="1.3"):
        cfg = compose("eval", overrides=["pipeline=realtime_seeded", "threshold=0.5"])
    return build_pipeline({**pipeline_settings(cfg), **overrides})


def test_compile_needs_a_bool_and_a_compiler(monkeypatch):
    import mvgnn.models.crg as crg

    with pytest.raises(ValueError, match="compile: 'yes' is not true or false"):
        _realtime_seeded(compile="yes")
    monkeypatch.setattr(crg, "_cpp_compiler", lambda: None)
    with pytest.warns(RuntimeWarning, match="needs a C\\+\\+ compiler.*scores eagerly"):
        pipeline = _realtime_seeded(compile=True)
    assert pipeline.refiner._compiled_dense is None


@pytest.mark.slow
def test_compiled_crg_finds_the_eager_centres_and_counts_the_same_flops(frames):
    from mvgnn.bench import _flops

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
