"""The detection noise model and synthetic 2D evidence (mvgnn.data.noise)."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from mvgnn.data.detection_stats import detection_statistics
from mvgnn.data.frame import Evidence2D
from mvgnn.data.noise import (
    BODY25_TO_CANONICAL15_CANDIDATES,
    DetectionNoiseModel,
    NoiseModelError,
    canonical15_candidates,
    occlusion_mask,
    synthesize_evidence,
)
from mvgnn.data.readers import load_shipped_rig
from mvgnn.geometry import Camera, look_at_rotation, project
from mvgnn.skeletons import get_skeleton

CANONICAL = get_skeleton("canonical15")
J = CANONICAL.num_joints
ROOT = CANONICAL.index("hip_centre")

# Everything off: a detector that reports every visible joint exactly, and nothing else.
EXACT = DetectionNoiseModel(
    jitter_px=[0.0] * J,
    miss_rate=[0.0] * J,
    false_rate=[0.0] * J,
    person_miss_rate=0.0,
    outlier_rate=0.0,
    false_person_rate=0.0,
    occlusion_miss_rate=0.0,
    occlusion_jitter_scale=1.0,
    occlusion_score_scale=1.0,
)


def standing(x: float, y: float, z0: float = 0.0) -> torch.Tensor:
    """A canonical15 stick figure (mm) standing at (x, y), feet at z0."""
    left = [1420, 1130, 860, 950, 510, 80]  # shoulder .. ankle
    height = torch.tensor([1450, 1640, 950, *left, *left]).double()
    side = torch.tensor([0, 0, 0, 180, 200, 210, 100, 110, 110, -180, -200, -210, -100, -110, -110])
    pose = torch.stack([torch.zeros(J), side.double(), height + z0], dim=-1)
    return pose + torch.tensor([x, y, 0.0], dtype=torch.float64)


@pytest.fixture(scope="module")
def shelf():
    return load_shipped_rig("shelf").cameras.to(torch.float64)


def scene(people: int, rng: np.random.Generator) -> torch.Tensor:
    """``people`` standing in the Shelf capture area (the floor around the origin)."""
    xy = rng.uniform(-1500, 1500, (people, 2))
    return torch.stack([standing(x, y) for x, y in xy]) if people else torch.zeros(0, J, 3)


def projected(poses, cameras):
    pixels, depth = project(poses.reshape(-1, 3), cameras, return_depth=True)
    V = cameras.K.shape[0]
    return pixels.reshape(V, -1, J, 2), depth.reshape(V, -1, J)


def inside_image(pixels, depth, cameras):
    size = cameras.image_size.to(pixels.dtype)[:, None, None]
    return (
        (depth > 100)
        & (pixels >= 0).all(-1)
        & (pixels[..., 0] <= size[..., 0] - 1)
        & (pixels[..., 1] <= size[..., 1] - 1)
    )


# --- the parameters ---------------------------------------------------------------------


def test_default_model_loads_and_round_trips():
    model = DetectionNoiseModel.default()
    assert "Shelf" in model.fitted_on and "0-149" in model.fitted_on
    assert len(model.jitter_px) == J and all(v >= 0 for v in model.jitter_px)
    plain = model.to_dict()
    assert all(isinstance(v, (float, str, list)) for v in plain.values())
    assert DetectionNoiseModel.from_dict(plain) == model


def test_save_and_load(tmp_path):
    model = DetectionNoiseModel().replace(outlier_rate=0.2, miss_rate=[0.1] * J)
    path = tmp_path / "noise.yaml"
    model.save(path, header="a test model")
    assert path.read_text().startswith("# a test model\n")
    assert DetectionNoiseModel.load(path) == model


@pytest.mark.parametrize(
    ("changes", "message"),
    [
        ({"miss_rate": [0.1] * 14}, "'miss_rate' has 14 values, expected 15"),
        ({"miss_rate": [0.1] * 14 + [1.5]}, r"'miss_rate'\[14\] \(right_ankle\) = 1.5"),
        ({"jitter_px": 3.0}, "'jitter_px' = 3.0, expected 15 numbers"),
        ({"outlier_rate": -0.1}, "'outlier_rate' = -0.1, expected >= 0"),
        ({"false_score_mean": 1.0}, "'false_score_mean' = 1.0, expected < 1"),
        ({"outlier_scale": "wide"}, "'outlier_scale' = 'wide', expected a number"),
        ({"false_person_min_depth_mm": 5000.0, "false_person_max_depth_mm": 3000.0}, "below"),
        ({"blur": 1.0}, "unknown field"),
    ],
)
def test_bad_parameters_are_named(changes, message):
    with pytest.raises(NoiseModelError, match=message) as info:
        DetectionNoiseModel.from_dict(changes, source="conf/noise.yaml")
    assert str(info.value).startswith("conf/noise.yaml: ")


def test_body25_mapping_is_by_name():
    body25 = get_skeleton("body25").joints
    names = [body25[b] for b in BODY25_TO_CANONICAL15_CANDIDATES]
    assert names[:3] == ["neck", "left_ear", "mid_hip"]
    assert names[3:] == list(CANONICAL.joints[3:])
    joints = [np.full((b % 3, 3), float(b)) for b in range(25)]  # joint b: b % 3 candidates
    keypoints, joint = canonical15_candidates(joints)
    for j, b in enumerate(BODY25_TO_CANONICAL15_CANDIDATES):
        assert (keypoints[joint == j] == b).all() and (joint == j).sum() == b % 3


# --- synthesis ------------------------------------------------------------------------------


def test_deterministic_for_a_seed(shelf):
    poses = scene(4, np.random.default_rng(1))
    model = DetectionNoiseModel.default()
    a = synthesize_evidence(poses, shelf, model, np.random.default_rng(7))
    b = synthesize_evidence(poses, shelf, model, np.random.default_rng(7))
    c = synthesize_evidence(poses, shelf, model, np.random.default_rng(8))
    for field in ("keypoints", "keypoint_view", "keypoint_joint", "keypoint_person", "centres"):
        assert torch.equal(getattr(a, field), getattr(b, field))
    assert a.keypoints.shape != c.keypoints.shape or not torch.equal(a.keypoints, c.keypoints)


def test_two_d_groups_are_the_people_an_ideal_parse_finds(shelf):
    poses = scene(3, np.random.default_rng(4))
    model = DetectionNoiseModel.default().replace(false_person_rate=1.0, false_rate=(0.5,) * J)
    evidence = synthesize_evidence(poses, shelf, model, np.random.default_rng(2))
    group, person = evidence.keypoint_group, evidence.keypoint_person
    true = person >= 0
    assert torch.equal(group[true], person[true])
    # False candidates: scattered ones ungrouped, each false person one group of its own.
    false_people = group[~true][group[~true] >= 0]
    assert (~true).any() and (group[~true] == -1).any() and (false_people >= 3).all()
    for g in false_people.unique():
        assert evidence.keypoint_view[group == g].unique().numel() == 1
        assert torch.bincount(evidence.keypoint_joint[group == g]).max() == 1
    roots = evidence.keypoint_joint == ROOT
    assert torch.equal(evidence.centre_group, group[roots])
    # Without groups: the same draw, no group fields.
    bare = synthesize_evidence(poses, shelf, model, np.random.default_rng(2), groups=False)
    assert bare.keypoint_group is None and bare.centre_group is None
    assert torch.equal(bare.keypoints, evidence.keypoints)


def test_exact_detector_reports_every_visible_joint(shelf):
    poses = scene(3, np.random.default_rng(2))
    evidence = synthesize_evidence(poses, shelf, EXACT, np.random.default_rng(0))
    pixels, depth = projected(poses, shelf)
    visible = inside_image(pixels, depth, shelf)
    assert evidence.keypoints.shape[0] == int(visible.sum())
    v, p, j = evidence.keypoint_view, evidence.keypoint_person, evidence.keypoint_joint
    assert visible[v, p, j].all()
    torch.testing.assert_close(
        evidence.keypoints[:, :2].double(), pixels[v, p, j], atol=1e-3, rtol=0
    )


def test_shared_offset_moves_every_view_to_one_point(shelf):
    """offset_mm alone: each true candidate is the projection of one displaced 3D point per
    person and joint (every view agrees), which is not the ground-truth joint."""
    from mvgnn.data.detection_stats import triangulation_statistics

    poses = scene(2, np.random.default_rng(3))
    model = EXACT.replace(offset_mm=[40.0] * J)
    evidence = synthesize_evidence(poses, shelf, model, np.random.default_rng(0))
    stats = triangulation_statistics([(evidence, poses, shelf)])
    assert stats["n"][-1] > 20
    assert stats["residual_px"][-1] < 1e-3  # the views agree
    # Median length of a 3D Gaussian offset of 40 mm per axis: about 62 mm.
    assert 35 < stats["error_3d_mm"][-1] < 95
    # Per-view jitter alone: the views disagree, and triangulation averages it down.
    jitter = EXACT.replace(jitter_px=[5.0] * J)
    evidence = synthesize_evidence(poses, shelf, jitter, np.random.default_rng(0))
    stats = triangulation_statistics([(evidence, poses, shelf)])
    assert stats["residual_px"][-1] > 1.0


def test_no_offset_keeps_the_random_stream(shelf):
    """A model without the shared offset draws exactly what it drew before the term existed
    (the stream is untouched), and the old per-view model stays loadable."""
    from mvgnn.data.noise.model import DEFAULT_NOISE_MODEL_PATH

    old = DetectionNoiseModel.load(DEFAULT_NOISE_MODEL_PATH.with_name("noise_shelf_per_view.yaml"))
    assert not any(old.offset_mm)
    assert any(DetectionNoiseModel.default().offset_mm)
    poses = scene(3, np.random.default_rng(4))
    a = synthesize_evidence(poses, shelf, old, np.random.default_rng(5))
    b = synthesize_evidence(
        poses, shelf, old.replace(offset_mm=[0.0] * J), np.random.default_rng(5)
    )
    c = synthesize_evidence(
        poses, shelf, old.replace(offset_mm=[1e-9] * J), np.random.default_rng(5)
    )
    torch.testing.assert_close(a.keypoints, b.keypoints)
    assert a.keypoints.shape != c.keypoints.shape or not torch.equal(a.keypoints, c.keypoints)


def test_labels_counts_and_centres_are_consistent(shelf):
    poses = scene(4, np.random.default_rng(3))
    model = DetectionNoiseModel.default().replace(false_person_rate=1.0)
    evidence = synthesize_evidence(poses, shelf, model, np.random.default_rng(1))
    v, j, p = evidence.keypoint_view, evidence.keypoint_joint, evidence.keypoint_person
    assert evidence.joints == "canonical15" and evidence.num_views == 5
    assert ((p >= -1) & (p < 4)).all() and (p == -1).any() and (p >= 0).any()
    # Grouped by view, then joint.
    key = v * J + j
    assert (key[1:] >= key[:-1]).all()
    # At most one true candidate per (view, person, joint).
    true = p >= 0
    cells = (v[true] * 4 + p[true]) * J + j[true]
    assert cells.unique().numel() == cells.numel()
    # The centres are the root candidates, labels included.
    root = j == ROOT
    assert torch.equal(evidence.centres, evidence.keypoints[root])
    assert torch.equal(evidence.centre_view, v[root])
    assert torch.equal(evidence.centre_person, p[root])
    scores = evidence.keypoints[:, 2]
    assert ((scores >= 0) & (scores <= 1)).all()
    size = shelf.image_size[v].float()
    assert ((evidence.keypoints[:, :2] >= 0) & (evidence.keypoints[:, :2] <= size - 1)).all()


def test_truncation_no_true_candidate_outside_the_image(shelf):
    rng = np.random.default_rng(4)
    model = DetectionNoiseModel.default()
    outside_seen = 0
    for _ in range(20):
        # Wide placement: many people stand partly outside some views.
        poses = torch.stack([standing(*rng.uniform(-4000, 4000, 2)) for _ in range(4)])
        pixels, depth = projected(poses, shelf)
        visible = inside_image(pixels, depth, shelf)
        outside_seen += int((~visible).sum())
        evidence = synthesize_evidence(poses, shelf, model, rng)
        true = evidence.keypoint_person >= 0
        v, p = evidence.keypoint_view[true], evidence.keypoint_person[true]
        j = evidence.keypoint_joint[true]
        assert visible[v, p, j].all()
    assert outside_seen > 100  # the test did put joints outside the images


def test_no_candidate_of_a_point_the_distortion_folds_into_the_image():
    # A Panoptic-like barrel distortion: far outside the field of view the polynomial turns
    # back, and a point 63 degrees off the axis projects near the image centre.
    K = [[1400.0, 0.0, 960.0], [0.0, 1400.0, 540.0], [0.0, 0.0, 1.0]]
    camera = Camera.create(
        [K], [torch.eye(3).tolist()], [[0.0, 0.0, 0.0]], dist=[[-0.28, 0.17, 0.0, 0.0, -0.04]],
        image_size=[[1920, 1080]], dtype=torch.float64,
    )  # fmt: skip
    depth = 4000.0
    pose = torch.stack([torch.linspace(-0.3, 0.3, J), torch.linspace(-0.2, 0.2, J)], -1)
    pose = torch.cat([pose * depth, torch.full((J, 1), depth)], -1).double()
    folded = CANONICAL.index("left_wrist")
    pose[folded] = torch.tensor([2.0 * depth, 0.0, depth])
    pixels, depths = projected(pose[None], camera)
    assert inside_image(pixels, depths, camera).all()  # the fold lands inside the image
    evidence = synthesize_evidence(pose[None], camera, EXACT, np.random.default_rng(0))
    joints = set(evidence.keypoint_joint.tolist())
    assert joints == set(range(J)) - {folded}


def _two_in_a_row(cameras: Camera):
    """Person 0 in front of camera 0 on its axis, person 1 right behind along the same ray."""
    centre = cameras.center[0]
    front = standing(0.0, 0.0)
    front_root = front[ROOT]
    behind_root = centre + (front_root - centre) * 1.6
    behind = front - front_root + behind_root
    return torch.stack([front, behind])


def test_occlusion_by_a_nearer_person_in_that_view_only(shelf):
    poses = _two_in_a_row(shelf)
    pixels, depth = projected(poses, shelf)
    focal = ((shelf.K[:, 0, 0] + shelf.K[:, 1, 1]) / 2).numpy()
    occluded = occlusion_mask(pixels.numpy(), depth.numpy(), focal, EXACT)
    assert occluded[0, 1].sum() >= 10  # most of the person behind, in view 0
    assert not occluded[0, 0].any()  # the front person is never occluded there
    others = [v for v in range(1, 5) if occluded[v, 1].sum() == 0]
    assert others  # some other view sees the person behind unoccluded

    lost = EXACT.replace(occlusion_miss_rate=1.0)
    evidence = synthesize_evidence(poses, shelf, lost, np.random.default_rng(0))
    visible = inside_image(pixels, depth, shelf)
    for v in range(5):
        got = int(((evidence.keypoint_view == v) & (evidence.keypoint_person == 1)).sum())
        assert got == int((visible[v, 1] & torch.from_numpy(~occluded[v, 1])).sum())

    degraded = EXACT.replace(
        jitter_px=[2.0] * J, occlusion_jitter_scale=10.0, occlusion_score_scale=0.3
    )
    evidence = synthesize_evidence(poses, shelf, degraded, np.random.default_rng(0))
    v, p, j = evidence.keypoint_view, evidence.keypoint_person, evidence.keypoint_joint
    error = (evidence.keypoints[:, :2].double() - pixels[v, p, j]).norm(dim=-1)
    hit = torch.from_numpy(occluded)[v, p, j]
    assert (evidence.keypoints[hit, 2] <= 0.3).all()
    assert error[hit].median() > 4 * error[~hit].median()


def test_false_persons_at_the_configured_rate(shelf):
    rate, frames = 1.5, 200
    model = EXACT.replace(false_person_rate=rate, false_person_joint_rate=1.0)
    rng = np.random.default_rng(5)
    counts = []
    for _ in range(frames):
        evidence = synthesize_evidence(torch.zeros(0, J, 3), shelf, model, rng)
        assert (evidence.keypoint_person == -1).all()
        # A false person's root is placed at a pixel inside the image: one centre each.
        counts.append(torch.bincount(evidence.centre_view, minlength=5))
    counts = torch.stack(counts).double()
    n = counts.numel()
    assert abs(counts.mean().item() - rate) < 4 * (rate / n) ** 0.5
    assert abs(counts.var().item() - rate) < 0.25 * rate  # Poisson: variance = mean

    none = synthesize_evidence(torch.zeros(0, J, 3), shelf, EXACT, rng)
    assert none.keypoints.shape == (0, 3) and none.centres.shape == (0, 3)


def test_false_candidates_at_the_configured_rate(shelf):
    rates = [0.0] * J
    rates[4] = 0.8
    model = EXACT.replace(false_rate=rates, false_near_fraction=0.5)
    rng = np.random.default_rng(6)
    poses = scene(2, rng)
    total = 0
    frames = 200
    for _ in range(frames):
        evidence = synthesize_evidence(poses, shelf, model, rng)
        false = evidence.keypoint_person == -1
        assert (evidence.keypoint_joint[false] == 4).all()
        total += int(false.sum())
    expected = 0.8 * frames * 5
    assert abs(total - expected) < 4 * expected**0.5


def test_empty_scene_and_a_view_that_sees_nobody(shelf):
    model = DetectionNoiseModel.default()
    empty = synthesize_evidence(torch.zeros(0, J, 3), shelf, model, np.random.default_rng(0))
    assert isinstance(empty, Evidence2D) and empty.num_views == 5
    assert (empty.keypoint_person == -1).all() and empty.keypoint_person.shape[0] == len(
        empty.keypoints
    )

    # Camera 1 looks away from the person: its view holds false candidates only.
    toward = torch.tensor([4000.0, 0.0, 1500.0], dtype=torch.float64)
    rotations = torch.stack(
        [
            look_at_rotation(toward, torch.zeros(3, dtype=torch.float64)),
            look_at_rotation(toward, toward * 2),
        ]
    )
    K = torch.tensor([[1000.0, 0, 640], [0, 1000, 360], [0, 0, 1]], dtype=torch.float64)
    cameras = Camera.create(
        K.expand(2, 3, 3),
        rotations,
        -(rotations @ toward),
        torch.zeros(2, 5),
        image_size=[[1280, 720]] * 2,
        dtype=torch.float64,
    )
    poses = standing(0.0, 0.0)[None]
    evidence = synthesize_evidence(poses, cameras, model, np.random.default_rng(0))
    assert ((evidence.keypoint_view == 1) & (evidence.keypoint_person >= 0)).sum() == 0
    assert ((evidence.keypoint_view == 0) & (evidence.keypoint_person == 0)).sum() > 5
    only_view_1 = evidence.subset_views([1])
    assert only_view_1.num_views == 1


def test_bad_input_is_named(shelf):
    model = DetectionNoiseModel()
    with pytest.raises(ValueError, match=r"poses has shape \(2, 14, 3\), expected \[P, 15, 3\]"):
        synthesize_evidence(torch.zeros(2, 14, 3), shelf, model, np.random.default_rng(0))
    with pytest.raises(TypeError, match=r"numpy\.random\.Generator"):
        synthesize_evidence(torch.zeros(0, J, 3), shelf, model, torch.Generator())


def test_statistics_see_the_parameters(shelf):
    """The measured miss rate and error follow the model's miss rate and jitter."""
    rng = np.random.default_rng(9)
    poses = [scene(2, rng) for _ in range(40)]
    model = EXACT.replace(jitter_px=[4.0] * J, miss_rate=[0.3] * J)
    samples = [(synthesize_evidence(p, shelf, model, rng), p, shelf) for p in poses]
    summary = detection_statistics(samples).summary()
    assert abs(summary["miss"][-1] - 0.3) < 0.03
    # 2D Gaussian of std 4 px per axis: the radial median is 4 sqrt(2 ln 2) = 4.71 px.
    assert abs(summary["median_px"][-1] - 4 * np.sqrt(2 * np.log(2))) < 0.3
    assert summary["false_per_view"][-1] == 0


# --- against the real Shelf detections ---------------------------------------------------------


def _real_samples(data_dir, frames):
    from mvgnn.data.readers import (
        read_4dassoc_calibration,
        read_4dassoc_detection_views,
        read_skeletons,
    )
    from mvgnn.skeletons import get_mapping

    root = data_dir / "shelf" / "4d_association"
    rig = read_4dassoc_calibration(root / "calibration.json")
    views = read_4dassoc_detection_views(root / "detection", rig)
    ground_truth = read_skeletons(root / "gt.txt")
    to_canonical = get_mapping("shelf14_to_canonical15")
    real, poses = [], []
    for f in frames:
        people = [to_canonical(p[:14]) for _, p in sorted(ground_truth[f].items())]
        pose = torch.from_numpy(np.stack(people)) if people else torch.zeros(0, J, 3)
        kps, vs, js = [], [], []
        for v, view in enumerate(views):
            kp, joint = canonical15_candidates(view[f].joints)
            kps.append(kp)
            js.append(joint)
            vs.append(np.full(len(joint), v))
        kp = torch.from_numpy(np.concatenate(kps)).float()
        vt, jt = torch.from_numpy(np.concatenate(vs)), torch.from_numpy(np.concatenate(js))
        evidence = Evidence2D(kp, vt, jt, kp[jt == ROOT], vt[jt == ROOT], len(views), "canonical15")
        real.append((evidence, pose, rig.cameras))
        poses.append(pose)
    return real, poses, rig.cameras


def test_default_model_matches_real_shelf_on_held_out_frames(data_dir):
    """Frames 150-300 were not seen by the fit. Tolerances: pooled median nearest-candidate
    error within 30 %, each joint's within 40 %, pooled miss rate within 0.03, mean score of
    true candidates within 0.05. False-candidate counts are not compared: on these frames
    the detector sees more people than the ground truth annotates (see noise_model.md)."""
    real, poses, cameras = _real_samples(data_dir, range(150, 301))
    rng = np.random.default_rng(0)
    model = DetectionNoiseModel.default()
    synthetic = [(synthesize_evidence(p, cameras, model, rng), p, cameras) for p in poses]
    r = detection_statistics(real).summary()
    s = detection_statistics(synthetic).summary()
    with np.printoptions(precision=3, suppress=True, linewidth=150):
        print("median px real", r["median_px"], "\n          syn ", s["median_px"])
        print("miss real", r["miss"], "\n     syn ", s["miss"])
    assert abs(s["median_px"][-1] / r["median_px"][-1] - 1) < 0.30
    assert (np.abs(s["median_px"][:J] / r["median_px"][:J] - 1) < 0.40).all()
    assert abs(s["miss"][-1] - r["miss"][-1]) < 0.03
    assert abs(s["true_score"][-1] - r["true_score"][-1]) < 0.05
    # What the views agree on: the residual about the candidates' own triangulation and the
    # triangulated joints' error (a per-view-only model misses both by 40-80 %).
    from mvgnn.data.detection_stats import triangulation_statistics

    rt, st = triangulation_statistics(real), triangulation_statistics(synthetic)
    assert abs(st["residual_px"][-1] / rt["residual_px"][-1] - 1) < 0.25
    assert abs(st["error_3d_mm"][-1] / rt["error_3d_mm"][-1] - 1) < 0.20


def test_scaled_multiplies_every_error_and_only_the_errors():
    model = DetectionNoiseModel.default()
    assert model.scaled(1.0) == model
    twice = model.scaled(2.0)
    assert twice.jitter_px == tuple(2 * v for v in model.jitter_px)
    assert twice.bias_px == tuple(2 * v for v in model.bias_px)
    assert twice.offset_mm == tuple(2 * v for v in model.offset_mm)
    assert twice.false_rate == tuple(2 * v for v in model.false_rate)
    assert twice.person_miss_rate == 2 * model.person_miss_rate
    assert twice.occlusion_jitter_scale - 1 == 2 * (model.occlusion_jitter_scale - 1)
    for kept in ("true_score_mean", "false_near_sigma_px", "outlier_scale", "reference_depth_mm"):
        assert getattr(twice, kept) == getattr(model, kept)
    # Probabilities stop at 1.
    assert model.replace(occlusion_miss_rate=0.8).scaled(2.0).occlusion_miss_rate == 1.0
    with pytest.raises(NoiseModelError, match=r"noise level -1\.0"):
        model.scaled(-1)


def test_the_zero_preset_is_a_perfect_detector(shelf):
    """The issue's 'zero': every rate and pixel error 0, occluded joints as sharp as others;
    every joint a view sees is reported at its exact projection, nothing else."""
    from mvgnn.data.datamodules.base import noise_model_from_config
    from mvgnn.data.noise import ERROR_RATES, NOISE_PRESETS

    zero = noise_model_from_config("zero")
    assert set(NOISE_PRESETS) == {"zero", "clean"}
    assert max(zero.jitter_px) == max(zero.bias_px) == 0 and zero.occlusion_jitter_scale == 1
    assert all(max(np.atleast_1d(getattr(zero, name))) == 0 for name in ERROR_RATES)
    poses = scene(3, np.random.default_rng(5))
    evidence = synthesize_evidence(poses, shelf, zero, np.random.default_rng(0))
    pixels, depth = projected(poses, shelf)
    visible = inside_image(pixels, depth, shelf)
    assert (evidence.keypoint_person >= 0).all()
    assert evidence.keypoints.shape[0] == int(visible.sum())
    v, p, j = evidence.keypoint_view, evidence.keypoint_person, evidence.keypoint_joint
    torch.testing.assert_close(
        evidence.keypoints[:, :2].double(), pixels[v, p, j], atol=1e-3, rtol=0
    )
    clean = noise_model_from_config("clean")
    assert clean.jitter_px == (1.5,) * 15 and clean.person_miss_rate == 0.005
    assert noise_model_from_config({"base": "clean", "level": 2}).jitter_px == (3.0,) * 15
    with pytest.raises(ValueError, match=r"data\.noise\.base = 'dirty'"):
        noise_model_from_config({"base": "dirty"})
