"""The search of CRG: lattices, levels, the coarse-to-fine search, the cube variant, 3D NMS."""

from __future__ import annotations

import itertools
import math

import pytest
import torch

from mvgnn.models.search import (
    SearchResult,
    ball_lattice,
    coarse_to_fine_search,
    cube_lattice,
    cube_search,
    nms_3d,
    ray_pair_seeds,
    ray_points,
    search_levels,
    weighted_mean_refinement,
)


class PeakScorer:
    """A known confidence field: the max over peaks of a Gaussian of ``width`` mm; records
    every call so tests can count queries and calls."""

    def __init__(self, peaks, width: float = 250.0):
        self.peaks = torch.as_tensor(peaks, dtype=torch.float64).reshape(-1, 3)
        self.width = width
        self.calls: list[int] = []

    def __call__(self, points):
        self.calls.append(int(points.shape[0]))
        d2 = torch.cdist(points.double(), self.peaks).square().min(dim=1).values
        return torch.exp(-d2 / (2 * self.width**2)).to(points.dtype)


def _r3(n: int) -> int:
    """Ways of writing n as an ordered sum of three squares of integers (with signs)."""
    m = math.isqrt(n)
    return sum(
        1 for a, b, c in itertools.product(range(-m, m + 1), repeat=3) if a * a + b * b + c * c == n
    )


def test_levels_follow_the_paper_schedule():
    assert search_levels() == [(300.0, 200.0), (180.0, 50.0)]
    # eps = 10: steps 200, 50, 12.5 (>= 10), and 3.125 < 10 stops.
    levels = search_levels(eps=10.0)
    assert [s for _, s in levels] == [200.0, 50.0, 12.5]
    assert [r for r, _ in levels] == pytest.approx([300.0, 180.0, 108.0])
    with pytest.raises(ValueError, match="step_factor"):
        search_levels(step_factor=1.0)


def test_ball_lattice_counts_what_the_geometry_says():
    # Level 0: |n| <= 300 / 200 = 1.5, so |n|^2 in {0, 1, 2}: 1 + 6 + 12 = 19 points.
    level0 = ball_lattice(300.0, 200.0)
    assert level0.shape == (sum(_r3(n) for n in range(3)), 3) == (19, 3)
    # Level 1: |n| <= 180 / 50 = 3.6, |n|^2 <= 12.96: sum of r3(0..12) = 179.
    assert ball_lattice(180.0, 50.0).shape[0] == sum(_r3(n) for n in range(13)) == 179
    # A radius exactly on lattice points includes them (r = step: the 6 axis neighbours).
    assert ball_lattice(100.0, 100.0).shape[0] == 7
    for radius, step in [(300.0, 200.0), (180.0, 50.0), (123.0, 40.0)]:
        pts = ball_lattice(radius, step, dtype=torch.float64)
        assert torch.equal(pts[0], torch.zeros(3))  # the current best is re-scored
        assert (pts.norm(dim=1) <= radius + 1e-9).all()
        units = pts / step
        assert torch.allclose(units, units.round())
        assert torch.unique(units.round(), dim=0).shape[0] == pts.shape[0]


def test_cube_lattice_is_the_official_8_cubed_grid():
    cube = cube_lattice(200.0, 8, dtype=torch.float64)
    assert cube.shape == (512, 3)
    assert cube.min().item() == -200.0 and cube.max().item() == 200.0
    axis = torch.unique(cube[:, 0])
    assert torch.allclose(axis.diff(), torch.full((7,), 400.0 / 7, dtype=torch.float64))


def test_coarse_to_fine_converges_to_the_peak_within_eps_with_one_call_per_level():
    torch.manual_seed(0)
    peaks = torch.tensor([[0.0, 0.0, 900.0], [2000.0, -1500.0, 1000.0]], dtype=torch.float64)
    # Coarse centres up to 150 mm off (each axis), two of them on the first person.
    proposals = torch.cat([peaks, peaks[:1]]) + (torch.rand(3, 3, dtype=torch.float64) - 0.5) * 300
    scorer = PeakScorer(peaks)
    result = coarse_to_fine_search(scorer, proposals, score_threshold=0.0)
    assert scorer.calls == [3 * 19, 3 * 179]  # vectorised: one scorer call per level
    assert result.queries == sum(scorer.calls) == 3 * 198
    # The duplicate proposal of person 0 is suppressed; each person is found within eps.
    assert result.centres.shape == (2, 3)
    error = torch.cdist(peaks, result.centres).min(dim=1).values
    assert (error < 50.0).all(), error
    # Converged scores are near the peak value (1), best first.
    assert (result.scores > 0.95).all() and (result.scores.diff() <= 0).all()


def test_search_score_threshold_and_empty_inputs():
    scorer = PeakScorer([[0.0, 0.0, 1000.0]])
    far = torch.tensor([[0.0, 0.0, 1000.0], [4000.0, 0.0, 1000.0]])
    result = coarse_to_fine_search(scorer, far, score_threshold=0.5)
    assert result.centres.shape == (1, 3) and result.queries == 2 * 198
    empty = coarse_to_fine_search(scorer, torch.zeros(0, 3))
    assert empty.centres.shape == (0, 3) and empty.queries == 0
    with pytest.raises(ValueError, match="expected \\[P, 3\\]"):
        coarse_to_fine_search(scorer, torch.zeros(4))
    with pytest.raises(ValueError, match="scorer returned"):
        coarse_to_fine_search(lambda p: p[:, 0:1], far)


def test_nms_3d_keeps_the_best_and_is_greedy():
    centres = torch.tensor([[0.0, 0, 0], [250.0, 0, 0], [500.0, 0, 0], [3000.0, 0, 0]])
    scores = torch.tensor([0.9, 0.8, 0.7, 0.95])
    # 3 is best (alone); 0 suppresses 1; 2 is 500 from 0 and its suppressor 1 is gone.
    assert nms_3d(centres, scores, 300.0).tolist() == [3, 0, 2]
    assert nms_3d(centres, scores, 600.0).tolist() == [3, 0]
    assert nms_3d(centres, scores, 0.0).tolist() == [3, 0, 1, 2]
    assert nms_3d(torch.zeros(0, 3), torch.zeros(0), 300.0).numel() == 0


def _greedy_nms(centres: torch.Tensor, scores: torch.Tensor, distance: float) -> list[int]:
    """The textbook greedy NMS, one centre at a time (ties: the earlier index first)."""
    order = sorted(range(len(scores)), key=lambda i: (-float(scores[i]), i))
    kept = []
    for i in order:
        if all(float((centres[i] - centres[k]).norm()) > distance for k in kept):
            kept.append(i)
    return kept


def test_nms_3d_equals_the_textbook_greedy_pass_with_ties():
    g = torch.Generator().manual_seed(0)
    for _ in range(200):
        m = int(torch.randint(0, 40, (1,), generator=g))
        # A coarse lattice and few score levels: coincident centres, ties in score and
        # centres exactly at the suppression distance.
        centres = torch.randint(0, 6, (m, 3), generator=g).double() * 200
        scores = torch.randint(0, 4, (m,), generator=g).double()
        distance = float(torch.randint(0, 4, (1,), generator=g)) * 200
        assert nms_3d(centres, scores, distance).tolist() == _greedy_nms(centres, scores, distance)


def test_ray_points_cover_the_box_part_of_each_ray():
    center, size = torch.tensor([0.0, 0.0, 1000.0]), torch.tensor([8000.0, 6000.0, 2000.0])
    origins = torch.tensor([[0.0, -9000.0, 1000.0], [0.0, -9000.0, 5000.0], [100.0, 0.0, 500.0]])
    directions = torch.tensor([[0.0, 1.0, 0.0], [0.0, 1.0, 0.0], [1.0, 0.0, 0.0]])
    points, ray = ray_points(origins, directions, center, size, step=200.0)
    inside = ((points - center).abs() <= size / 2 + 1e-3).all(dim=1)
    assert inside.all()
    # Ray 0 crosses 6000 mm of box: 30 points 200 apart; ray 1 passes above it; ray 2 starts
    # inside at x = 100 and leaves at x = 4000: 3900 mm, round(19.5) = 20 points.
    assert torch.bincount(ray, minlength=3).tolist() == [30, 0, 20]
    first = points[ray == 0]
    assert torch.allclose(first[:, 1].diff(), torch.full((29,), 200.0))
    assert first[0, 1].item() == pytest.approx(-3000.0 + 100.0)
    assert points[ray == 2][0, 0].item() == pytest.approx(100.0 + 100.0)


def test_cube_search_with_ray_seeds_finds_an_unmatched_person():
    peaks = torch.tensor([[0.0, 0.0, 900.0], [1500.0, 800.0, 1000.0]])
    scorer = PeakScorer(peaks, width=300.0)
    # Person 0 has a coarse centre; person 1 only a single-view ray through it.
    origin = torch.tensor([[1500.0, -6000.0, 1800.0]])
    direction = peaks[1] - origin[0]
    direction = (direction / direction.norm())[None]
    space = dict(space_center=(0.0, 0.0, 1000.0), space_size=(8000.0, 8000.0, 2000.0))
    result = cube_search(
        scorer, peaks[:1] + 60.0, ray_origins=origin, ray_directions=direction,
        score_threshold=0.5, **space,
    )  # fmt: skip
    ray_count = ray_points(origin, direction, step=200.0, **space)[0].shape[0]
    assert scorer.calls == [ray_count, 2 * 512]
    assert result.queries == ray_count + 2 * 512
    assert result.centres.shape == (2, 3)
    # Within half a cube cell's diagonal (28.6 sqrt 3 = 49.5 mm) of each peak.
    error = torch.cdist(peaks, result.centres).min(dim=1).values
    assert (error < 50.0).all(), error
    # Without rays the unmatched person is missed.
    alone = cube_search(PeakScorer(peaks, width=300.0), peaks[:1] + 60.0, **space)
    assert alone.centres.shape == (1, 3) and alone.queries == 512


def _rays_through(point, origins):
    origins = torch.as_tensor(origins, dtype=torch.float64)
    d = torch.as_tensor(point, dtype=torch.float64) - origins
    return origins, d / d.norm(dim=1, keepdim=True)


SPACE = dict(space_center=(0.0, 0.0, 1000.0), space_size=(8000.0, 8000.0, 2000.0))


def test_ray_pair_seeds_are_where_rays_of_two_cameras_meet():
    person = torch.tensor([1000.0, -500.0, 900.0], dtype=torch.float64)
    cams = [[-4000.0, -4000.0, 2500.0], [4000.0, -4000.0, 2500.0], [0.0, 4500.0, 2500.0]]
    origins, directions = _rays_through(person, cams)
    seeds = ray_pair_seeds(origins, directions, max_gap=200.0, **SPACE)
    # Three cameras: three pairs, each meeting exactly at the person.
    assert seeds.shape == (3, 3)
    torch.testing.assert_close(seeds, person.expand(3, 3))
    # Ordered by gap: a pair that meets exactly comes before one that misses by 100 mm.
    off = torch.tensor([[3000.0, 2000.0, 900.0]], dtype=torch.float64)
    o2, d2 = _rays_through(off[0], cams[:2])
    d2[1] = (off[0] + torch.tensor([0.0, 0.0, 100.0], dtype=torch.float64)) - o2[1]
    d2[1] = d2[1] / d2[1].norm()
    both = ray_pair_seeds(torch.cat([o2, origins[:2]]), torch.cat([d2, directions[:2]]),
                          max_gap=200.0, **SPACE)  # fmt: skip
    assert both.shape == (2, 3) and (both[0] - person).norm() < 1e-6
    # Two candidates of one camera (same origin) never pair, however close their rays.
    same = torch.cat([origins[:1], origins[:1]])
    other = torch.tensor([[1000.0, -400.0, 900.0]], dtype=torch.float64) - origins[0]
    twin = torch.cat([directions[:1], other / other.norm()])
    assert ray_pair_seeds(same, twin, max_gap=200.0, **SPACE).shape == (0, 3)
    # A ray lifted 300 mm misses the other by 300 mm: kept at max_gap 400, not at 200.
    lifted = origins[1] + torch.tensor([0.0, 0.0, 300.0], dtype=torch.float64)
    pair_o = torch.stack([origins[0], lifted])
    pair_d = torch.stack([directions[0], directions[1]])
    assert ray_pair_seeds(pair_o, pair_d, max_gap=200.0, **SPACE).shape == (0, 3)
    (mid,) = ray_pair_seeds(pair_o, pair_d, max_gap=400.0, **SPACE)
    assert (mid - person).norm() < 300.0
    # Behind a camera (the rays meet at negative depth), outside the box, parallel: none.
    assert ray_pair_seeds(origins[:2], -directions[:2], max_gap=200.0, **SPACE).shape == (0, 3)
    high = torch.tensor([0.0, 0.0, 5000.0], dtype=torch.float64)
    assert ray_pair_seeds(*_rays_through(high, cams[:2]), max_gap=200.0, **SPACE).shape[0] == 0
    parallel = torch.tensor([[1.0, 0.0, 0.0], [1.0, 0.0, 0.0]], dtype=torch.float64)
    assert ray_pair_seeds(origins[:2], parallel, max_gap=1e9, **SPACE).shape == (0, 3)
    assert ray_pair_seeds(origins[:0], directions[:0], **SPACE).shape == (0, 3)


def test_seeded_search_finds_a_person_the_matcher_missed_for_one_query_a_seed():
    peaks = torch.tensor([[0.0, 0.0, 900.0], [1500.0, 800.0, 1000.0]], dtype=torch.float64)
    cams = [[-4000.0, -4000.0, 2500.0], [4000.0, -4000.0, 2500.0], [0.0, 4500.0, 2500.0]]
    # Person 1 has no proposal, only the unmatched rays of three views through it ...
    seeds = ray_pair_seeds(*_rays_through(peaks[1], cams), max_gap=200.0, **SPACE)
    # ... plus a seed where nobody is (scores ~0: dropped) and one inside person 0's ball.
    seeds = torch.cat([seeds, torch.tensor([[-3000.0, 3000.0, 900.0], [50.0, 0.0, 900.0]])])
    scorer = PeakScorer(peaks)
    result = coarse_to_fine_search(scorer, peaks[:1] + 40.0, score_threshold=0.5, seeds=seeds)
    # The seed 50 mm from person 0's proposal lies in its ball and the 3 on person 1 thin to
    # one before scoring: one call scores 2 seeds; the one where nobody is scores ~0, so
    # 2 proposals x 198 queries follow.
    assert scorer.calls == [2, 2 * 19, 2 * 179]
    assert result.queries == 2 + 2 * 198
    assert result.centres.shape == (2, 3)
    assert (torch.cdist(peaks, result.centres).min(dim=1).values < 50.0).all()
    # Without seeds person 1 is missed; seeds below the threshold add nothing.
    assert coarse_to_fine_search(PeakScorer(peaks), peaks[:1] + 40.0).centres.shape == (1, 3)
    high = coarse_to_fine_search(PeakScorer(peaks), peaks[:1] + 40.0, seeds=seeds,
                                 seed_threshold=1.01)  # fmt: skip
    assert high.centres.shape == (1, 3) and high.queries == 2 + 198
    # Unrefined seeds: scored in the first level's call, the kept one joins where it is.
    once = PeakScorer(peaks)
    skip = coarse_to_fine_search(once, peaks[:1] + 40.0, score_threshold=0.5, seeds=seeds,
                                 refine_seeds=False)  # fmt: skip
    assert once.calls == [19 + 2, 179] and skip.queries == 2 + 198
    assert skip.centres.shape == (2, 3)
    kept = skip.centres[torch.cdist(skip.centres, peaks[1:]).argmin(dim=0)]
    assert torch.equal(kept, seeds[:1].to(kept))  # not moved
    torch.testing.assert_close(skip.centres[0], result.centres[0])  # person 0 as before
    alone = PeakScorer(peaks)
    only = coarse_to_fine_search(alone, torch.zeros(0, 3), seeds=seeds, refine_seeds=False)
    # Without proposals the seed beside person 0 is kept too: 3 seeds, 2 people, one call.
    assert alone.calls == [3] and only.centres.shape == (2, 3) and only.queries == 3
    # Thinning keeps the first of seeds closer than nms_distance / 2, whatever their scores.
    near_pair = torch.tensor([[1500.0, 800.0, 1100.0], [1500.0, 800.0, 1000.0]])
    first = PeakScorer(peaks)
    coarse_to_fine_search(first, torch.zeros(0, 3), seeds=near_pair, nms_distance=300.0)
    assert first.calls[0] == 1
    apart = PeakScorer(peaks)
    coarse_to_fine_search(apart, torch.zeros(0, 3), seeds=near_pair, nms_distance=100.0)
    assert apart.calls[0] == 2
    # Seeds alone (no proposal at all) are searched too.
    alone = coarse_to_fine_search(PeakScorer(peaks), torch.zeros(0, 3), seeds=seeds)
    assert alone.centres.shape == (2, 3)


def test_weighted_mean_refinement_is_the_weighted_mean_of_the_ball():
    peaks = torch.tensor([[0.0, 0.0, 900.0], [2500.0, 0.0, 900.0]], dtype=torch.float64)
    scorer = PeakScorer(peaks)
    off = peaks + torch.tensor([[80.0, -60.0, 40.0], [-50.0, 30.0, 70.0]], dtype=torch.float64)
    found = SearchResult(off, torch.tensor([0.5, 0.99], dtype=torch.float64), 100)
    out = weighted_mean_refinement(scorer, found, 250.0, 100.0, 3.0)
    assert scorer.calls == [2 * 81]  # both balls in one call
    assert out.queries == 100 + 2 * 81
    ball = ball_lattice(250.0, 100.0, dtype=torch.float64)
    order = [1, 0]  # best first: centre 0's ball lifts it to its best point, below 0.99
    for rank, i in enumerate(order):  # the definition, one centre at a time
        points = off[i] + ball
        w = scorer(points) ** 3
        torch.testing.assert_close(out.centres[rank], (w[:, None] * points).sum(0) / w.sum())
        want = max(float(found.scores[i]), float(scorer(points).max()))
        assert out.scores[rank].item() == pytest.approx(want)
    # On a symmetric bump the mean moves each centre towards its peak.
    before = (off - peaks[order]).norm(dim=1)
    assert ((out.centres - peaks[order]).norm(dim=1) < 0.8 * before[order]).all()
    # NMS and the threshold come after: a duplicate goes, a low centre is lifted or dropped.
    twice = SearchResult(torch.cat([off[:1], off[:1] + 100.0]), torch.tensor([0.1, 0.2]), 0)
    one = weighted_mean_refinement(scorer, twice, nms_distance=300.0, score_threshold=0.9)
    assert one.centres.shape == (1, 3) and one.scores[0] > 0.9
    far = SearchResult(torch.tensor([[9000.0, 0.0, 900.0]]), torch.tensor([0.2]), 0)
    assert weighted_mean_refinement(scorer, far, score_threshold=0.3).centres.shape == (0, 3)


def test_weighted_mean_refinement_averages_out_a_spike():
    # A broad bump at the origin and a narrow, higher spike 120 mm off it: the best single
    # query is the spike; one weighted mean of the ball around it moves it a third of the
    # way to the bump (a ball centred off a bump averages part of it).
    def scorer(points):
        bump = torch.exp(-points.square().sum(1) / (2 * 200.0**2))
        spike = 1.2 * torch.exp(-(points - torch.tensor([120.0, 0.0, 0.0])).square().sum(1) / 50.0)
        return torch.maximum(bump, spike)

    found = SearchResult(torch.tensor([[120.0, 0.0, 0.0]]), torch.tensor([1.2]), 0)
    out = weighted_mean_refinement(scorer, found, 250.0, 100.0, 1.0)
    assert out.centres[0].norm() < 90.0 and out.centres[0, 1:].abs().max() < 1e-3


def test_weighted_mean_refinement_edge_cases():
    nothing = SearchResult(torch.zeros(0, 3), torch.zeros(0), 7)
    assert weighted_mean_refinement(PeakScorer([[0.0, 0.0, 0.0]]), nothing) is nothing
    zero = SearchResult(torch.tensor([[1.0, 2.0, 3.0]]), torch.tensor([0.6]), 0)
    out = weighted_mean_refinement(lambda p: torch.zeros(p.shape[0]), zero)
    assert torch.equal(out.centres, zero.centres)  # a ball that scores 0 everywhere: stays
    for bad in ({"radius": 0.0}, {"step": -1.0}, {"power": 0.0}):
        with pytest.raises(ValueError, match="weighted_mean_refinement"):
            weighted_mean_refinement(PeakScorer([[0.0, 0.0, 0.0]]), zero, **bad)
