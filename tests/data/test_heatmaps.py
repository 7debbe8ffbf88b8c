"""Heatmaps of the 2D candidates: rendered on a grid and evaluated analytically."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest
import torch

from mvgnn.data.features import FeatureMaps, FeatureSource
from mvgnn.data.frame import Evidence2D
from mvgnn.data.heatmaps import (
    CENTRE_CHANNEL,
    EXPONENT_CUTOFF,
    NUM_CHANNELS,
    AnalyticHeatmaps,
    SigmaRule,
    candidate_sigmas,
    cut_exp,
    render_heatmaps,
)
from mvgnn.data.heatmaps import analytic as analytic_module

SIZE = (160, 120)  # (width, height) px: 40 x 30 cells at stride 4


def random_evidence(seed: int, num_views: int = 2, per_channel: int = 3, size=SIZE, **extras):
    """Random canonical15 candidates: ``per_channel`` per (view, joint), 2 centres per view,
    persons 0..2 or -1."""
    g = torch.Generator().manual_seed(seed)
    k = num_views * 15 * per_channel
    view = torch.arange(num_views).repeat_interleave(15 * per_channel)
    joint = torch.arange(15).repeat_interleave(per_channel).repeat(num_views)
    xy = torch.rand(k, 2, generator=g, dtype=torch.float64) * torch.tensor(size)
    score = 0.2 + 0.8 * torch.rand(k, 1, generator=g, dtype=torch.float64)
    person = torch.randint(-1, 3, (k,), generator=g)
    centres = torch.cat(
        [
            torch.rand(2 * num_views, 2, generator=g, dtype=torch.float64) * torch.tensor(size),
            torch.rand(2 * num_views, 1, generator=g, dtype=torch.float64),
        ],
        dim=1,
    )
    return Evidence2D(
        keypoints=torch.cat([xy, score], dim=1),
        keypoint_view=view,
        keypoint_joint=joint,
        centres=centres,
        centre_view=torch.arange(num_views).repeat_interleave(2),
        num_views=num_views,
        joints="canonical15",
        keypoint_person=person,
        centre_person=torch.randint(-1, 3, (2 * num_views,), generator=g),
        extras=extras,
    )


def brute_force(evidence: Evidence2D, pixels: torch.Tensor, rule=None) -> torch.Tensor:
    """The heatmap function, one candidate at a time (python loops): ``[V, N, 16]``."""
    sigma_k, sigma_c = candidate_sigmas(evidence, rule)
    out = torch.zeros(pixels.shape[0], pixels.shape[1], NUM_CHANNELS, dtype=torch.float64)
    tables = [
        (evidence.keypoints, evidence.keypoint_view, evidence.keypoint_joint, sigma_k),
        (
            evidence.centres,
            evidence.centre_view,
            torch.full_like(evidence.centre_view, CENTRE_CHANNEL),
            sigma_c,
        ),
    ]
    for rows, views, channels, sigmas in tables:
        for row, v, c, s in zip(rows.double(), views, channels, sigmas.double()):
            d2 = ((pixels[v].double() - row[:2]) ** 2).sum(-1)
            value = row[2].clamp(0, 1) * torch.exp(-d2 / (2 * s**2))
            out[v, :, c] = torch.maximum(out[v, :, c], value)
    return out


def interior_points(num_views: int, n: int, size, seed: int, margin: float = 2.0):
    """Random pixels between the first and last cell centres (where bilinear sampling
    interpolates and never reads the zero padding)."""
    g = torch.Generator().manual_seed(seed)
    lo, hi = margin, torch.tensor(size, dtype=torch.float64) - 1 - margin
    return lo + torch.rand(num_views, n, 2, generator=g, dtype=torch.float64) * (hi - lo)


# --- the function ---------------------------------------------------------------------------
def test_analytic_heatmaps_equal_the_brute_force_maximum():
    evidence = random_evidence(0)
    source = AnalyticHeatmaps(evidence, SIZE, dtype=torch.float64)
    pixels = interior_points(2, 300, SIZE, seed=1, margin=-0.4)
    got = source.sample(pixels)
    assert got.shape == (2, 300, NUM_CHANNELS)
    torch.testing.assert_close(got, brute_force(evidence, pixels), rtol=1e-12, atol=1e-12)
    assert isinstance(source, FeatureSource) and source.num_channels == 16
    assert source.max_candidates == 3
    assert source.counts.sum() == evidence.keypoints.shape[0] + evidence.centres.shape[0]


def test_analytic_heatmaps_zero_outside_the_image_and_differentiable():
    evidence = random_evidence(2)
    source = AnalyticHeatmaps(evidence, SIZE, dtype=torch.float64)
    w, h = SIZE
    outside = torch.tensor([[[-0.6, 10.0], [w - 0.4, 10.0], [10.0, -0.6], [10.0, h - 0.4]]] * 2)
    assert source.sample(outside.double()).abs().max() == 0
    edge = torch.tensor([[[-0.5, 10.0], [w - 0.5, h - 0.5]]] * 2, dtype=torch.float64)
    torch.testing.assert_close(source.sample(edge), brute_force(evidence, edge))
    pixels = interior_points(2, 50, SIZE, seed=3).requires_grad_(True)
    source.sample(pixels).sum().backward()
    assert pixels.grad is not None and torch.isfinite(pixels.grad).all()
    assert pixels.grad.abs().sum() > 0


def test_analytic_heatmaps_read_zero_at_nan_and_far_pixels():
    # Queries outside the image move far away inside the sample; NaN pixels do too.
    evidence = random_evidence(2)
    source = AnalyticHeatmaps(evidence, SIZE)
    pixels = torch.tensor([[[math.nan, 10.0], [1e9, 1e9], [-1e9, 5.0], [20.0, 20.0]]] * 2)
    got = source.sample(pixels)
    assert torch.equal(got[:, :3], torch.zeros_like(got[:, :3]))
    torch.testing.assert_close(got[:, 3:], source.sample(pixels[:, 3:]))


def _query_layout(values: torch.Tensor, queries: int, reads: int) -> torch.Tensor:
    """``[V, Q R, 16]`` -> the reads' layout ``[Q, V, R 16]``."""
    views = values.shape[0]
    return (
        values.view(views, queries, reads, NUM_CHANNELS)
        .transpose(0, 1)
        .reshape(queries, views, reads * NUM_CHANNELS)
    )


def _reads_pixels(evidence, size, queries: int, reads: int, seed: int) -> torch.Tensor:
    """``[V, Q, R, 2]`` float32: near the candidates, anywhere, outside, NaN, far."""
    g = torch.Generator().manual_seed(seed)
    views = evidence.num_views
    pixels = interior_points(views, queries * reads, size, seed=seed, margin=-0.4)
    for v in range(views):
        own = evidence.keypoints[evidence.keypoint_view == v, :2].double()
        pick = own[torch.randint(own.shape[0], (-(-queries * reads // 2),), generator=g)]
        pixels[v, ::2] = pick + 20 * torch.randn(pick.shape, generator=g, dtype=torch.float64)
    w, h = size
    pixels[:, 1:8] = torch.tensor(
        [[-0.6, 10.0], [w - 0.4, 10.0], [10.0, -0.6], [10.0, h - 0.4], [math.nan, 5.0],
         [1e9, 1e9], [-0.5, h - 0.5]], dtype=torch.float64,
    )  # fmt: skip
    return pixels.view(views, queries, reads, 2).float()


def test_sample_reads_is_sample_in_the_query_layout():
    evidence = random_evidence(9, per_channel=17)  # beyond what the compiled kernel takes
    source = AnalyticHeatmaps(evidence, SIZE)
    pixels = _reads_pixels(evidence, SIZE, queries=7, reads=3, seed=10)
    want = _query_layout(source.sample(pixels.view(2, 21, 2)), 7, 3)
    assert torch.equal(source.sample_reads(pixels), want)
    # More than COMPILED_MAX_CANDIDATES a channel: the eager path, compiled or not.
    assert source.max_candidates > analytic_module.COMPILED_MAX_CANDIDATES
    assert torch.equal(source.sample_reads(pixels, compiled=True), want)
    with pytest.raises(ValueError, match=r"sample_reads: pixels has shape \(2, 21, 2\)"):
        source.sample_reads(pixels.view(2, 21, 2))


@pytest.mark.slow
def test_compiled_reads_equal_the_brute_force_maximum():
    # 5 candidates a joint channel and 2 centres: slots padded to 8, zero-score padding.
    size = (1920, 1080)
    evidence = random_evidence(11, size=size, per_channel=5)
    rule = SigmaRule(adaptive=False, sigma_px=16.97)
    source = AnalyticHeatmaps(evidence, size, sigma=rule)
    pixels = _reads_pixels(evidence, size, queries=40, reads=6, seed=12)
    got = source.sample_reads(pixels, compiled=True)
    assert got.shape == (40, 2, 6 * NUM_CHANNELS) and got.dtype == torch.float32
    flat = pixels.view(2, 240, 2).double()
    inside = ((flat >= -0.5) & (flat <= torch.tensor(size) - 0.5)).all(-1, keepdim=True)
    want = torch.where(inside, brute_force(evidence, flat, rule), 0.0)
    want = _query_layout(want, 40, 6)
    assert want.max() > 0.9 and (want == 0).any()
    # No lifted terms to cancel: closer to float64 than the eager float32 path (5e-4).
    assert ((got.double() - want).abs() <= 1e-5 * want + 1e-6).all(), (got - want).abs().max()
    eager = source.sample_reads(pixels)
    assert ((got - eager).abs() <= 5e-4 * eager + 1e-6).all()


def test_cut_exp_is_exp_above_the_cut_and_zero_below():
    exponent = torch.tensor([0.0, -1.0, -29.0, -EXPONENT_CUTOFF + 2e-3, -EXPONENT_CUTOFF - 1e-3,
                             -100.0, -1e30, -math.inf], dtype=torch.float64)  # fmt: skip
    want = torch.where(exponent > -EXPONENT_CUTOFF, exponent.exp(), 0.0)
    assert torch.equal(cut_exp(exponent), want)
    for dtype in (torch.float32, torch.float64):  # the clamped bulk reads exactly 0
        clamped = torch.full((1000,), -EXPONENT_CUTOFF, dtype=dtype)
        assert torch.equal(cut_exp(clamped), torch.zeros_like(clamped))
    inplace = exponent.clone()
    assert cut_exp(inplace, inplace=True) is inplace and torch.equal(inplace, want)
    tracked = exponent[:3].clone().requires_grad_(True)
    cut_exp(tracked).sum().backward()
    torch.testing.assert_close(tracked.grad, exponent[:3].exp())


def test_analytic_heatmaps_chunking_and_device_copy(monkeypatch):
    evidence = random_evidence(4)
    pixels = interior_points(2, 257, SIZE, seed=5).float()
    whole = AnalyticHeatmaps(evidence, SIZE).sample(pixels)
    monkeypatch.setattr(analytic_module, "_SAMPLE_CHUNK_ELEMENTS", 2 * 16 * 3 * 10)  # 10 a chunk
    chunked = AnalyticHeatmaps(evidence, SIZE).to(torch.float64).sample(pixels.double())
    torch.testing.assert_close(chunked.float(), whole)
    # With autograd the chunks' maxima are concatenated, without it written into one buffer.
    tracked = AnalyticHeatmaps(evidence, SIZE).sample(pixels.clone().requires_grad_(True))
    assert tracked.requires_grad
    assert torch.equal(tracked.detach(), AnalyticHeatmaps(evidence, SIZE).sample(pixels))
    # The float64 copy lifts its table again: the float64 function of the float32 table
    # (its positions and widths rounded to float32), not the float32 lift cast up.
    want = brute_force(evidence, pixels.double())
    torch.testing.assert_close(chunked, want, rtol=1e-5, atol=1e-6)


@pytest.mark.parametrize(("sigma_px", "rtol"), [(8.5, 2e-3), (16.97, 5e-4)])
def test_float32_exponents_keep_the_features(sigma_px, rtol):
    # The product of the lifted terms runs in the table's dtype: relative to the centre of a
    # 1920 x 1080 image, float32 keeps each feature to 1.4e-3 of its value at sigma 8.5 px
    # and 4e-4 at the models' 17 px (measured; uncentred terms would be ~4x larger).
    size = (1920, 1080)
    evidence = random_evidence(6, size=size, per_channel=4)
    rule = SigmaRule(adaptive=False, sigma_px=sigma_px)
    pixels = interior_points(2, 2000, size, seed=7, margin=-0.4)
    # And queries near each view's candidates, where the features are large.
    g = torch.Generator().manual_seed(8)
    near = []
    for v in range(2):
        own = evidence.keypoints[evidence.keypoint_view == v, :2].double()
        pick = own[torch.randint(own.shape[0], (2000,), generator=g)]
        near.append(pick + 2 * sigma_px * torch.randn(2000, 2, generator=g, dtype=torch.float64))
    near = torch.stack(near).clamp(min=0).minimum(torch.tensor(size, dtype=torch.float64) - 1)
    pixels = torch.cat([pixels, near], dim=1)
    got = AnalyticHeatmaps(evidence, size, sigma=rule).sample(pixels.float()).double()
    want = brute_force(evidence, pixels.float().double(), rule)
    assert want.max() > 0.9  # some queries sit on candidates
    assert ((got - want).abs() <= rtol * want + 1e-6).all(), (got - want).abs().max()


def test_sigma_rule_is_voxelposes_scale_adaptive_width():
    def voxelpose_sigma_image_px(extent_px: float) -> float:
        # lib/dataset/shelf_synthetic.py: human_scale = 2 * clip(e^2, 96^2 / 4, 4 * 96^2)
        # with e in heatmap px (stride 4); cur_sigma = SIGMA * sqrt(human_scale / 96^2).
        e = extent_px / 4.0
        scale = 2 * min(max(e * e, 96.0**2 / 4), 4 * 96.0**2)
        return 3.0 * math.sqrt(scale / 96.0**2) * 4.0

    extents = [50.0, 200.0, 384.0, 500.0, 1000.0]
    rows, person = [], []
    for p, e in enumerate(extents):  # one person per extent: a box e wide, e / 2 tall
        rows += [[100.0, 100.0, 1.0], [100.0 + e, 100.0 + e / 2, 1.0], [150.0, 120.0, 1.0]]
        person += [p, p, p]
    rows.append([10.0, 10.0, 1.0])  # a false positive
    person.append(-1)
    evidence = Evidence2D(
        keypoints=torch.tensor(rows, dtype=torch.float64),
        keypoint_view=torch.zeros(len(rows), dtype=torch.long),
        keypoint_joint=torch.arange(len(rows)) % 15,
        centres=torch.tensor([[120.0, 110.0, 0.9], [5.0, 5.0, 0.5]], dtype=torch.float64),
        centre_view=torch.zeros(2, dtype=torch.long),
        num_views=1,
        joints="canonical15",
        keypoint_person=torch.tensor(person),
        centre_person=torch.tensor([3, 7]),  # person 7 has no keypoints in the view
    )
    sigma_k, sigma_c = candidate_sigmas(evidence)
    want = torch.tensor([voxelpose_sigma_image_px(e) for e in extents], dtype=torch.float64)
    torch.testing.assert_close(sigma_k[:-1].view(-1, 3), want[:, None].expand(-1, 3))
    assert sigma_k[-1] == pytest.approx(12 * math.sqrt(2))  # the default for unknown people
    assert sigma_c[0] == pytest.approx(voxelpose_sigma_image_px(500.0))
    assert sigma_c[1] == pytest.approx(12 * math.sqrt(2))

    fixed = SigmaRule(adaptive=False, default_px=7.0)
    assert torch.all(candidate_sigmas(evidence, fixed)[0] == 7.0)
    override = {"keypoint_sigma": torch.full((len(rows),), 3.0), "centre_sigma": [4.0, 5.0]}
    evidence.extras.update(override)
    sk, sc = candidate_sigmas(evidence)
    assert torch.all(sk == 3.0) and sc.tolist() == [4.0, 5.0]
    assert SigmaRule.from_dict(fixed.to_dict()) == fixed


def test_sigma_groups_from_extras_when_persons_are_unknown():
    evidence = random_evidence(6)
    grouped = replace(
        evidence,
        keypoint_person=None,
        centre_person=None,
        extras={"keypoint_group": evidence.keypoint_person, "centre_group": evidence.centre_person},
    )
    for a, b in zip(candidate_sigmas(evidence), candidate_sigmas(grouped)):
        torch.testing.assert_close(a, b)


@pytest.mark.parametrize(
    "rule", [dict(sigma_px=0.0), dict(min_scale=2.0, max_scale=1.0), dict(default_px=-1.0)]
)
def test_sigma_rule_rejects_bad_values(rule):
    with pytest.raises(ValueError, match="SigmaRule"):
        SigmaRule(**rule)


def test_gaussians_are_cut_below_exp_minus_30_only():
    sigma = 10.0
    evidence = Evidence2D(
        keypoints=torch.tensor([[200.0, 200.0, 1.0]], dtype=torch.float64),
        keypoint_view=torch.tensor([0]),
        keypoint_joint=torch.tensor([0]),
        centres=torch.zeros(0, 3, dtype=torch.float64),
        centre_view=torch.zeros(0, dtype=torch.long),
        num_views=1,
        joints="canonical15",
        extras={"keypoint_sigma": [sigma], "centre_sigma": []},
    )
    r = sigma * math.sqrt(2 * EXPONENT_CUTOFF)  # where the exponent reaches -30
    pixels = torch.tensor([[[200.0 + 0.99 * r, 200.0], [200.0 + 1.01 * r, 200.0]]]).double()
    got = AnalyticHeatmaps(evidence, (400, 400), dtype=torch.float64).sample(pixels)[0, :, 0]
    assert got[0] == pytest.approx(math.exp(-(0.99**2) * EXPONENT_CUTOFF)) and got[1] == 0
    maps = render_heatmaps(evidence, (400, 400), stride=1, dtype=torch.float64).maps[0, 0]
    assert maps[200, 200 + int(0.99 * r)] > 0 and maps[200, 200 + int(1.01 * r) + 1] == 0


# --- rendering ------------------------------------------------------------------------------
def test_render_puts_the_peak_on_the_cell_and_the_score_on_top():
    # Cell (i, j) = (7, 10) of a stride-4 map is centred on image pixel (4 j + 1.5, 4 i + 1.5).
    evidence = Evidence2D(
        keypoints=torch.tensor([[41.5, 29.5, 0.8], [41.5, 29.5, 0.3]]),
        keypoint_view=torch.tensor([0, 1]),
        keypoint_joint=torch.tensor([4, 4]),
        centres=torch.tensor([[81.5, 9.5, 1.7]]),  # a score above 1 is clamped
        centre_view=torch.tensor([1]),
        num_views=2,
        joints="canonical15",
    )
    maps = render_heatmaps(evidence, (104, 76), stride=4)
    assert isinstance(maps, FeatureMaps) and maps.maps.shape == (2, 16, 19, 26)
    m = maps.maps
    assert m[0, 4].argmax() == 7 * 26 + 10 and m[1, 4].argmax() == 7 * 26 + 10
    assert m[0, 4, 7, 10] == pytest.approx(0.8) and m[1, 4, 7, 10] == pytest.approx(0.3)
    assert m[1, CENTRE_CHANNEL, 2, 20] == pytest.approx(1.0)
    others = torch.ones(16, dtype=torch.bool)
    others[4] = False
    assert m[0, others].abs().max() == 0
    # Sides that are not multiples of the stride round up (the cells shrink a little).
    assert render_heatmaps(evidence, (101, 75), stride=4).maps.shape == (2, 16, 19, 26)


def test_render_of_nothing_is_zero_and_errors_name_the_problem():
    evidence = random_evidence(7)
    empty = Evidence2D(
        keypoints=torch.zeros(0, 3),
        keypoint_view=torch.zeros(0, dtype=torch.long),
        keypoint_joint=torch.zeros(0, dtype=torch.long),
        centres=torch.zeros(0, 3),
        centre_view=torch.zeros(0, dtype=torch.long),
        num_views=3,
        joints="canonical15",
    )
    assert render_heatmaps(empty, SIZE).maps.abs().max() == 0
    assert AnalyticHeatmaps(empty, SIZE).sample(torch.zeros(3, 4, 2)).abs().max() == 0
    with pytest.raises(ValueError, match=r"image_size has shape \(3,\)"):
        render_heatmaps(evidence, (1, 2, 3))
    with pytest.raises(ValueError, match="stride"):
        render_heatmaps(evidence, SIZE, stride=0)
    with pytest.raises(ValueError, match=r"pixels has shape \(2, 5\)"):
        AnalyticHeatmaps(evidence, SIZE).sample(torch.zeros(2, 5))
    coco = replace(evidence, joints="coco17")
    with pytest.raises(ValueError, match="canonical15"):
        AnalyticHeatmaps(coco, SIZE)


@pytest.mark.parametrize("stride", [2, 4, 8])
def test_rendered_and_analytic_agree_within_the_bilinear_bound_one_gaussian(stride):
    """One candidate per (view, channel): bilinear interpolation of one Gaussian errs by at
    most s (h_x^2 + h_y^2) / (8 sigma^2) (|d^2/dx^2 exp(-x^2 / 2 s^2)| <= 1 / s^2)."""
    size = (150, 110)
    sig = torch.linspace(8.0, 30.0, 2 * 15)
    full = random_evidence(8, per_channel=1, size=size)
    # One centre per view (drop the second), so that channel 15 holds one Gaussian too.
    evidence = replace(
        full,
        centres=full.centres[::2],
        centre_view=full.centre_view[::2],
        centre_person=None,
        extras={"keypoint_sigma": sig, "centre_sigma": [20.0, 20.0]},
    )
    maps = render_heatmaps(evidence, size, stride=stride, dtype=torch.float64)
    hx, hy = size[0] / maps.maps.shape[-1], size[1] / maps.maps.shape[-2]
    pixels = interior_points(2, 2000, size, seed=9, margin=hx)
    exact = AnalyticHeatmaps(evidence, size, dtype=torch.float64).sample(pixels)
    error = (maps.sample(pixels) - exact).abs()  # [V, N, 16]
    sk, sc = candidate_sigmas(evidence)
    sigma = torch.cat([sk.view(2, 15), sc.view(2, 1)], dim=1)  # [V, 16]
    score = torch.cat(
        [evidence.keypoints[:, 2].view(2, 15), evidence.centres[:, 2].view(2, 1)], dim=1
    )
    bound = score * (hx**2 + hy**2) / (8 * sigma**2)
    assert torch.all(error <= bound[:, None, :] + 1e-9)
    # The bound is tight enough to see a misaligned grid: half a cell off breaks it.
    shifted = FeatureMaps(maps.maps, maps.image_size + torch.tensor([hx, 0.0], dtype=torch.float64))
    assert (shifted.sample(pixels) - exact).abs().gt(bound[:, None, :]).any()


def test_rendered_and_analytic_agree_within_the_max_bounds_many_candidates():
    """With several Gaussians per channel the max keeps the lower bound (I max >= max I) and
    is bounded above by the Lipschitz constant times the cell diagonal."""
    size = (200, 140)
    evidence = random_evidence(10, num_views=3, per_channel=5, size=size)
    maps = render_heatmaps(evidence, size, stride=4, dtype=torch.float64)
    pixels = interior_points(3, 3000, size, seed=11, margin=4.0)
    exact = AnalyticHeatmaps(evidence, size, dtype=torch.float64).sample(pixels)
    diff = maps.sample(pixels) - exact
    sk, sc = candidate_sigmas(evidence)
    scores = torch.cat([evidence.keypoints[:, 2], evidence.centres[:, 2]])
    sigmas = torch.cat([sk, sc])
    second_order = float((scores / sigmas**2).max()) * (16 + 16) / 8
    lipschitz = float((scores * math.exp(-0.5) / sigmas).max()) * math.hypot(4, 4)
    assert diff.min() >= -second_order - 1e-9
    assert diff.max() <= lipschitz + 1e-9
    assert diff.abs().max() > 0  # the points are off the grid


# A standing person (canonical15, mm, floor at z = 0, left = +y).
STANDING = [
    [0, 0, 1450], [0, 0, 1640], [0, 0, 950],
    [0, 180, 1420], [0, 200, 1130], [0, 210, 860], [0, 100, 950], [0, 110, 510], [0, 110, 80],
    [0, -180, 1420], [0, -200, 1130], [0, -210, 860], [0, -100, 950], [0, -110, 510],
    [0, -110, 80],
]  # fmt: skip


def test_synthetic_evidence_renders_and_samples_alike():
    noise = pytest.importorskip("mvgnn.data.noise")
    from mvgnn.data.readers import load_shipped_rig

    rig = load_shipped_rig("shelf")
    poses = torch.tensor(STANDING, dtype=torch.float32)[None].repeat(3, 1, 1)
    poses[0, :, :2] += torch.tensor([0.0, 500.0])
    poses[1, :, :2] += torch.tensor([1500.0, -1200.0])
    poses[2, :, :2] += torch.tensor([-500.0, 1500.0])
    model = noise.DetectionNoiseModel()  # the generic model: needs no shipped file
    evidence = noise.synthesize_evidence(poses, rig.cameras, model, np.random.default_rng(0))
    size = rig.cameras.image_size
    sk, _ = candidate_sigmas(evidence)
    true = evidence.keypoint_person >= 0
    assert sk[true].min() >= 0.5 * 12 * math.sqrt(2) - 1e-4
    assert sk[true].max() <= 2 * 12 * math.sqrt(2) + 1e-4
    assert sk[true].max() > 1.2 * sk[true].min()  # near and far people differ in size
    maps = render_heatmaps(evidence, size)
    pixels = torch.stack(
        [interior_points(1, 500, tuple(s.tolist()), seed=12, margin=4.0)[0] for s in size]
    ).float()
    exact = AnalyticHeatmaps(evidence, size).sample(pixels)
    assert (maps.sample(pixels) - exact).abs().max() < 0.06
