"""CRG and the MLP-Baseline: network paths, masking, view invariance, targets, training,
Lightning runs, checkpoints, the search with a trained scorer, and the configs."""

from __future__ import annotations

import math
from pathlib import Path

import lightning as L
import pytest
import torch

from mvgnn.data.datamodules import SyntheticDataModule
from mvgnn.data.graphs import count
from mvgnn.models.crg import (
    CRGModule,
    CRGNet,
    candidate_rays,
    centre_target,
    query_batch,
    query_tensors,
    sample_training_queries,
)
from mvgnn.models.mlp_baseline import MLPBaselineNet, num_parameters
from mvgnn.skeletons import mid_hip

CONF = Path(__file__).resolve().parents[2] / "conf"
SMALL = dict(descriptor_radii_px=(24.0,), descriptor_directions=4)  # K = 5 offsets: 80 dims
# + 2 body offsets (112 dims) and the views' mean descriptor embedded into every node.
BODY = dict(SMALL, body_offsets_mm=[[0.0, 0.0, 500.0], [0.0, 0.0, -400.0]],
            net={"view_mean_embed": 8})  # fmt: skip


#: The MLP-Baseline's net (conf/model/mlp_baseline.yaml): CRG's system with another network.
MLP_NET = {"_target_": "mvgnn.models.mlp_baseline.MLPBaselineNet", "num_views": 5}


def _mlp(**kw) -> CRGModule:
    return CRGModule(net=MLP_NET, **kw)


def _module(kind: str, **kw):
    if kind == "mlp":
        return _mlp(**SMALL, **kw)
    return CRGModule(**{**(BODY if kind == "crg_body" else SMALL), **kw})


def _datamodule(n: int = 4, batch_size: int = 2, **kw) -> SyntheticDataModule:
    return SyntheticDataModule(
        "shelf", noise="generic", sampler={"max_people": 3}, train_size=n, val_size=2,
        test_size=2, batch_size=batch_size, **kw,
    )  # fmt: skip


@pytest.fixture(scope="module")
def frames():
    dataset = _datamodule().dataset("train")
    return [dataset.frame(i) for i in range(3)]


def _dense(batch):
    v = int(torch.as_tensor(batch.views_per_query).reshape(-1)[0])
    b = batch.num_nodes // v
    return (batch.x.view(b, v, -1), batch.xyz.view(b, v, 3), batch.score.view(b, v, 1),
            batch.mask.view(b, v))  # fmt: skip


def _mixed_points(frame, n: int = 96, seed: int = 0):
    """Queries around the people, across the box, and 4 far below or above every view."""
    g = torch.Generator().manual_seed(seed)
    centres = mid_hip(frame.poses, frame.pose_joints)
    points = sample_training_queries(centres, frame.space_center, frame.space_size, n - 4,
                                     generator=g)  # fmt: skip
    far = torch.tensor([[0.0, 0.0, -50000.0], [3000.0, 0.0, -60000.0], [0.0, 0.0, 90000.0],
                        [-2000.0, 1000.0, 80000.0]])  # fmt: skip
    return torch.cat([points, far])


def test_query_batch_fields_and_network_shapes(frames):
    model = CRGModule(**SMALL)
    frame = frames[0]
    points = _mixed_points(frame, 40)
    batch = query_batch(frame, points, model.offsets)
    v = frame.num_views
    assert batch.num_queries == 40 and batch.views_per_query == v
    assert batch.x.shape == (40 * v, 16 * 5) and batch.score.shape == (40 * v, 1)
    assert batch.xyz.shape == (40 * v, 3) and batch.mask.dtype == torch.bool
    # The score is the centre channel (15) at the pixel, i.e. column 15 of the descriptor.
    torch.testing.assert_close(batch.score[:, 0], batch.x[:, 15])
    logits = model(batch)
    assert logits.shape == (40,)
    # The 4 far queries are seen by no view: -inf, the others finite.
    seen = batch.mask.view(40, v).any(1)
    assert not seen[-4:].any() and seen[:-4].any()
    assert torch.isneginf(logits[~seen]).all() and torch.isfinite(logits[seen]).all()


@pytest.mark.parametrize("body", [False, True])
def test_query_tensors_equal_the_batch_fields(frames, body):
    # The search's inputs (one projection of the queries and their body points, no PyG
    # batch) are the training batch's fields, viewed [Q, V, ...]; its mask and coordinates
    # are query_graphs' own.
    model = CRGModule(**(BODY if body else SMALL))
    frame = frames[1]
    points = _mixed_points(frame, 40)
    batch = query_batch(frame, points, model.offsets, body_offsets=model.body_offsets)
    tensors = query_tensors(frame, points, model.offsets, body_offsets=model.body_offsets)
    for got, want in zip(tensors, _dense(batch), strict=True):
        assert got.dtype == want.dtype
        torch.testing.assert_close(got, want, rtol=0, atol=0)
    assert (~tensors[3]).any() and tensors[3].any()
    torch.testing.assert_close(model.net.forward_dense(*tensors), model(batch), rtol=0, atol=0)
    with pytest.raises(ValueError, match="offsets must start with the origin"):
        query_tensors(frame, points, model.offsets[1:])
    empty = query_tensors(frame, points[:0], model.offsets, body_offsets=model.body_offsets)
    assert [tuple(t.shape) for t in empty] == [
        (0, frame.num_views, tensors[0].shape[-1]), (0, frame.num_views, 3),
        (0, frame.num_views, 1), (0, frame.num_views),
    ]  # fmt: skip


def test_query_tensors_read_any_feature_source(frames):
    from mvgnn.data.heatmaps import render_heatmaps
    from mvgnn.models.descriptors import MODEL_SIGMA

    model = CRGModule(**BODY)
    frame = frames[1]
    points = _mixed_points(frame, 30)
    maps = render_heatmaps(frame.evidence, frame.cameras.image_size, stride=2, sigma=MODEL_SIGMA)

    class SampleOnly:  # the FeatureSource protocol alone: no channel-first layout
        num_channels = maps.num_channels

        def sample(self, pixels):
            return maps.sample(pixels)

    rendered = query_tensors(frame, points, model.offsets, maps, model.body_offsets)
    plain = query_tensors(frame, points, model.offsets, SampleOnly(), model.body_offsets)
    for got, want in zip(plain, rendered, strict=True):
        assert torch.equal(got, want)
    analytic = query_tensors(frame, points, model.offsets, None, model.body_offsets)
    assert torch.equal(rendered[3], analytic[3])
    assert 0 < (rendered[0] - analytic[0]).abs().max() < 0.05  # the bilinear error at 2 px


@pytest.mark.parametrize("body", [False, True])
def test_dense_path_equals_sparse_path(frames, body):
    torch.manual_seed(0)
    model = CRGModule(**(BODY if body else SMALL))
    net = CRGNet(112 if body else 80, hidden_channels=24, visual_embed=16, coord_embed=4,
                 score_embed=4, edge_hidden=[20], head_hidden=12,
                 view_mean_embed=6 if body else 0)  # fmt: skip
    batch = query_batch(frames[1], _mixed_points(frames[1]), model.offsets,
                        body_offsets=model.body_offsets)  # fmt: skip
    assert (~batch.mask).any() and batch.mask.any()  # both kinds of nodes are exercised
    nodes = (batch.x, batch.xyz, batch.score, batch.mask)
    sparse = net(*nodes, batch.edge_index, batch.query_index, batch.num_queries)
    dense = net.forward_dense(*_dense(batch))
    assert torch.equal(torch.isneginf(sparse), torch.isneginf(dense))
    finite = torch.isfinite(dense)
    torch.testing.assert_close(sparse[finite], dense[finite], rtol=1e-5, atol=1e-5)
    # The sparse path drops edges out of masked nodes itself: a builder's full graph agrees.
    from mvgnn.data.graphs import query_graphs

    full = query_graphs(_mixed_points(frames[1]), frames[1].cameras, drop_masked_edges=False)
    again = net(*nodes, full.edge_index, batch.query_index, batch.num_queries)
    torch.testing.assert_close(again[finite], dense[finite], rtol=1e-5, atol=1e-5)


@pytest.mark.parametrize("kind", ["crg", "crg_body", "mlp"])
def test_masked_views_change_nothing(frames, kind):
    torch.manual_seed(1)
    model = _module(kind)
    batch = query_batch(frames[0], _mixed_points(frames[0]), model.offsets,
                        body_offsets=model.body_offsets)  # fmt: skip
    x, xyz, score, mask = _dense(batch)
    partly = mask.any(1) & ~mask.all(1)
    assert partly.any()
    base = model.net.forward_dense(x, xyz, score, mask)
    noisy = [t.clone() for t in (x, xyz, score)]
    for t in noisy:
        t[~mask] += 100.0 * torch.randn_like(t[~mask])
    torch.testing.assert_close(model.net.forward_dense(*noisy, mask), base)
    # ... while the same perturbation of seen nodes does change the output.
    seen_noise = [t.clone() for t in (x, xyz, score)]
    for t in seen_noise:
        t[mask] += torch.randn_like(t[mask])
    moved = model.net.forward_dense(*seen_noise, mask)
    assert (moved[partly] - base[partly]).abs().max() > 1e-3


@pytest.mark.parametrize("kind", ["crg", "crg_body"])
def test_view_order_invariance_and_another_view_count(frames, kind):
    torch.manual_seed(2)
    model = _module(kind)
    model.eval()
    body = model.body_offsets
    batch = query_batch(frames[2], _mixed_points(frames[2]), model.offsets, body_offsets=body)
    x, xyz, score, mask = _dense(batch)
    base = model.net.forward_dense(x, xyz, score, mask)
    perm = torch.tensor([3, 0, 4, 2, 1])
    permuted = model.net.forward_dense(x[:, perm], xyz[:, perm], score[:, perm], mask[:, perm])
    torch.testing.assert_close(permuted, base, rtol=1e-5, atol=1e-5)
    # The same frame through its views in another order gives the same confidences.
    reordered = frames[2].subset_views(perm.tolist())
    again = model(query_batch(reordered, _mixed_points(frames[2]), model.offsets,
                              body_offsets=body))  # fmt: skip
    torch.testing.assert_close(again, base, rtol=1e-5, atol=1e-5)
    # Built (and trained) for 5 views, it runs on 3 with no change; the MLP cannot.
    three = frames[2].subset_views([0, 2, 4])
    out = model(query_batch(three, _mixed_points(frames[2]), model.offsets, body_offsets=body))
    assert out.shape == base.shape
    mlp = _mlp(**SMALL)
    with pytest.raises(ValueError, match="built for 5 views"):
        mlp(query_batch(three, _mixed_points(frames[2]), mlp.offsets))


def test_training_target_and_query_sampling():
    centres = torch.tensor([[0.0, 0.0, 900.0], [1000.0, 0.0, 900.0]])
    points = torch.tensor([[0.0, 0.0, 900.0], [0.0, 200.0, 900.0], [600.0, 0.0, 900.0],
                           [500.0, 0.0, 900.0]])  # fmt: skip
    target = centre_target(points, centres, sigma=200.0)
    expected = [1.0, math.exp(-0.5), math.exp(-(400.0**2) / (2 * 200.0**2)),
                math.exp(-(500.0**2) / (2 * 200.0**2))]  # fmt: skip
    torch.testing.assert_close(target, torch.tensor(expected))
    assert centre_target(points, torch.zeros(0, 3)).eq(0).all()

    center, size = torch.tensor([500.0, -300.0, 1000.0]), torch.tensor([8000.0, 6000.0, 2000.0])
    g = torch.Generator().manual_seed(0)
    one = centres[:1]
    q = sample_training_queries(one, center, size, 5000, 0.8, 400.0, generator=g)
    assert q.shape == (5000, 3)
    positives, negatives = q[:4000], q[4000:]
    # Positives ~ N(X_j, 400^2) per axis; negatives uniform in the box (std = size / sqrt 12).
    torch.testing.assert_close(positives.mean(0), one[0], atol=40.0, rtol=0)
    torch.testing.assert_close(positives.std(0), torch.full((3,), 400.0), atol=25.0, rtol=0)
    assert ((negatives - center).abs() <= size / 2).all()
    torch.testing.assert_close(negatives.std(0), size / math.sqrt(12), rtol=0.06, atol=0)
    nobody = sample_training_queries(torch.zeros(0, 3), center, size, 100, generator=g)
    assert nobody.shape == (100, 3) and ((nobody - center).abs() <= size / 2).all()


def test_seed_queries_lie_around_the_seeds_and_default_to_the_papers():
    center, size = torch.tensor([0.0, 0.0, 1000.0]), torch.tensor([8000.0, 8000.0, 2000.0])
    centres = torch.tensor([[1000.0, 0.0, 900.0], [-1500.0, 500.0, 900.0]])
    seeds = torch.tensor([[3000.0, 3000.0, 500.0], [-3000.0, -3000.0, 1500.0]])
    plain = sample_training_queries(centres, center, size, 400, 0.8, 300.0,
                                    torch.Generator().manual_seed(3))  # fmt: skip
    # No seeds, or a zero share: the paper's draws, bit for bit.
    for kw in ({"seeds": seeds, "seed_fraction": 0.0}, {"seeds": torch.zeros(0, 3),
                                                         "seed_fraction": 0.5}):  # fmt: skip
        again = sample_training_queries(centres, center, size, 400, 0.8, 300.0,
                                        torch.Generator().manual_seed(3), **kw)  # fmt: skip
        torch.testing.assert_close(again, plain, rtol=0, atol=0)
    g = torch.Generator().manual_seed(4)
    q = sample_training_queries(centres, center, size, 4000, 0.8, 300.0, g, seeds, 0.25, 50.0)
    assert q.shape == (4000, 3)
    # 1,000 seed queries within a few sigma of a seed, 2,400 positives and 600 negatives.
    near_seed = torch.cdist(q, seeds).min(dim=1).values < 4 * 50.0
    seed_part = q[2400:3400]
    assert near_seed[2400:3400].all() and near_seed.sum() < 1000 + 30
    # The distance to a seed is chi with 3 degrees of freedom: mean sigma sqrt(8 / pi).
    spread = torch.cdist(seed_part, seeds).min(dim=1).values.mean()
    torch.testing.assert_close(
        spread, torch.tensor(50.0 * math.sqrt(8 / math.pi)), rtol=0.05, atol=0
    )
    assert torch.cdist(q[:2400], centres).min(dim=1).values.median() < 600.0
    assert ((q[3400:] - center).abs() <= size / 2).all()


def test_candidate_rays_pass_through_their_candidates(frames):
    from mvgnn.geometry import project

    frame = frames[0]
    origin, direction = candidate_rays(frame)
    ev = frame.evidence
    assert origin.shape == direction.shape == (ev.centres.shape[0], 3)
    torch.testing.assert_close(
        direction.norm(dim=-1), torch.ones(len(direction), dtype=direction.dtype)
    )
    torch.testing.assert_close(origin, frame.cameras.center[ev.centre_view])
    for depth in (2000.0, 6000.0):  # every point of a ray projects onto its candidate
        pixels = project(origin + depth * direction, frame.cameras)  # [V, C, 2]
        mine = pixels[ev.centre_view, torch.arange(len(origin))]
        # float32 cameras: ~1e-3 px of rounding at 2-6 m.
        torch.testing.assert_close(mine, ev.centres[:, :2].to(mine), rtol=0, atol=1e-2)


def test_training_with_seed_queries(frames):
    model = CRGModule(**SMALL, queries_per_frame=200, seed_fraction=0.3, seed_sigma=0.0)
    torch.manual_seed(0)
    batch = model.training_batch(frames[:1])
    plain = CRGModule(**SMALL, queries_per_frame=200)
    torch.manual_seed(0)
    paper = plain.training_batch(frames[:1])
    assert count(batch.num_queries) == count(paper.num_queries) == 200
    # With no jitter, 60 queries sit exactly on the frame's ray-pair seeds.
    from mvgnn.models.search import ray_pair_seeds

    frame = frames[0]
    seeds = ray_pair_seeds(*candidate_rays(frame), frame.space_center, frame.space_size, 150.0)
    assert seeds.shape[0] > 0
    xyz = batch.xyz.view(200, frame.num_views, 3)[:, 0].double()
    centre = torch.as_tensor(frame.space_center, dtype=torch.float64)
    points = xyz / 2 * torch.as_tensor(frame.space_size, dtype=torch.float64) + centre
    on_seed = torch.cdist(points, seeds.double()).min(dim=1).values < 1.0
    assert on_seed.sum() == 60
    loss, _ = model.loss(batch)
    assert torch.isfinite(loss)
    for bad in ({"seed_fraction": 1.0}, {"seed_fraction": -0.1}, {"seed_sigma": -1.0},
                {"seed_gap": 0.0}):  # fmt: skip
        with pytest.raises(ValueError, match="seed_fraction"):
            CRGModule(**SMALL, **bad)


def test_loss_ignores_unseen_queries_and_stays_finite(frames):
    model = CRGModule(**SMALL)
    batch = model.training_batch(frames[:2])
    assert batch.num_graphs == 2  # a graph per frame
    assert batch.target.shape == (count(batch.num_queries),) and (batch.target > 0.5).any()
    loss, mae = model.loss(batch)
    loss.backward()
    assert 0 < mae.item() < 1
    assert torch.isfinite(loss)
    assert all(torch.isfinite(p.grad).all() for p in model.parameters() if p.grad is not None)
    # Validation queries are reproducible (seeded by the frame index).
    a = model.training_batch(frames[:1], validation=True)
    b = model.training_batch(frames[:1], validation=True)
    assert torch.equal(a.xyz, b.xyz) and torch.equal(a.target, b.target)


def test_parameter_counts_match_for_the_ablation():
    crg, mlp = CRGModule(), _mlp()
    assert abs(num_parameters(mlp.net) - num_parameters(crg.net)) < 0.05 * num_parameters(crg.net)
    assert isinstance(mlp.net, MLPBaselineNet)


@pytest.mark.parametrize("kind", ["crg", "crg_body", "mlp"])
def test_overfits_a_small_batch(frames, kind):
    torch.manual_seed(0)
    model = _module(kind, queries_per_frame=96)
    batch = model.training_batch(frames)
    optimizer = torch.optim.Adam(model.parameters(), lr=3e-3)
    losses = []
    for _ in range(150):
        loss = model.loss(batch)[0]
        losses.append(loss.item())
        optimizer.zero_grad()
        loss.backward()
        optimizer.step()
    assert losses[-1] < 0.1 * losses[0], (losses[0], losses[-1])


def test_search_with_the_network_as_scorer(frames):
    model = CRGModule(**SMALL)
    frame = frames[0]
    truth = mid_hip(frame.poses, frame.pose_joints)
    result = model.refine(frame, truth + 50.0, score_threshold=0.0)
    assert result.queries == truth.shape[0] * 198
    assert result.centres.shape[1] == 3 and result.scores.shape == result.centres.shape[:1]
    official = CRGModule(search={"mode": "official"}, **SMALL)
    origin = frame.cameras.center[:1]
    direction = truth[:1] - origin
    direction = direction / direction.norm(dim=1, keepdim=True)
    out = official.refine(frame, truth, ray_origin=origin, ray_direction=direction,
                          score_threshold=0.0)  # fmt: skip
    assert out.queries > (truth.shape[0] + 1) * 512
    # Seeds from the rays of every 2D centre candidate: with no proposal at all, people are
    # still searched for; one query a seed, then 198 a kept seed.
    from mvgnn.geometry import pixel_rays
    from mvgnn.models.search import nms_3d, ray_pair_seeds

    seeded = CRGModule(search={"pair_seed_gap": 200.0, "pair_seed_rays": "all",
                               "pair_seed_threshold": 0.0}, **SMALL)  # fmt: skip
    seeded.load_state_dict(model.state_dict())
    ev = frame.evidence
    rays = pixel_rays(ev.centres[:, None, :2].double(), frame.cameras[ev.centre_view])
    seeds = ray_pair_seeds(rays.origin[:, 0], rays.direction[:, 0], frame.space_center,
                           frame.space_size, 200.0)  # fmt: skip
    rank = -torch.arange(seeds.shape[0], dtype=seeds.dtype)
    count = nms_3d(seeds, rank, 150.0).numel()  # thinned to one within nms_distance / 2
    nobody = seeded.refine(frame, torch.zeros(0, 3), score_threshold=0.0)
    assert count > 0 and nobody.queries > count and (nobody.queries - count) % 198 == 0
    assert nobody.centres.shape[0] > 0
    assert model.refine(frame, torch.zeros(0, 3), score_threshold=0.0).queries == 0
    # pair_seed_refine: false: the kept seeds skip the levels, so one query a seed in all.
    seeded.search_settings.pair_seed_refine = False
    unrefined = seeded.refine(frame, torch.zeros(0, 3), score_threshold=0.0)
    assert unrefined.queries == count and unrefined.centres.shape[0] > 0
    # The weighted mean of a ball around each centre found: one more call, 81 queries each.
    meaned = CRGModule(search={"mean_radius": 250.0, "mean_step": 100.0}, **SMALL)
    meaned.load_state_dict(model.state_dict())
    moved = meaned.refine(frame, truth + 50.0, score_threshold=0.0)
    assert moved.queries == result.queries + 81 * result.centres.shape[0]
    assert moved.scores.min() >= result.scores.min() - 1e-6  # the ball's best or the search's
    assert (moved.centres[:, None] - result.centres[None]).norm(dim=2).min(1).values.max() > 1.0
    # It receives the search's centres down to half the threshold and applies the threshold.
    strict = CRGModule(search={"mean_radius": 250.0, "score_threshold": 0.99}, **SMALL)
    strict.load_state_dict(model.state_dict())
    assert (strict.refine(frame, truth + 50.0).scores >= 0.99).all()
    with pytest.raises(ValueError, match=r"model\.search\.mean_power: -1"):
        CRGModule(search={"mean_power": -1.0})
    with pytest.raises(ValueError, match=r"model\.search\.pair_seed_refine: 'no' is not true"):
        CRGModule(search={"pair_seed_refine": "no"})
    with pytest.raises(ValueError, match=r"unknown model\.search keys"):
        CRGModule(search={"radius": 3.0})
    with pytest.raises(ValueError, match=r"model\.search\.mode"):
        CRGModule(search={"mode": "grid"})


@pytest.mark.parametrize("kind", ["crg", "crg_body", "mlp"])
def test_fast_dev_run_and_checkpoint_round_trip(tmp_path, frames, kind):
    dm = _datamodule(n=2)
    kw = dict(queries_per_frame=32, val_proposal_noise=100.0, search={"nms_distance": 250})
    if kind != "mlp":  # a narrower CRG, the body variant's view-mean embedding kept
        kw["net"] = {**(BODY["net"] if kind == "crg_body" else {}), "hidden_channels": 16}
    model = _module(kind, **kw)
    trainer = L.Trainer(
        fast_dev_run=True, accelerator="cpu", logger=False, enable_progress_bar=False,
        enable_model_summary=False, default_root_dir=tmp_path,
    )  # fmt: skip
    trainer.fit(model, datamodule=dm)
    assert torch.isfinite(trainer.callback_metrics["train/loss"])
    assert "val/centre_error_mm" in trainer.callback_metrics
    path = tmp_path / f"{kind}.ckpt"
    trainer.save_checkpoint(path)
    again = type(model).load_from_checkpoint(path)
    assert again.search_settings == model.search_settings
    assert again.search_settings.nms_distance == 250
    batch = model.training_batch(frames[:1], validation=True)
    model.eval()
    again.eval()
    torch.testing.assert_close(again(batch), model(batch))
    torch.testing.assert_close(again.body_offsets, model.body_offsets)


def test_body_offsets_read_the_evidence_where_they_point(frames):
    from mvgnn.geometry import project
    from mvgnn.models.descriptors import frame_features

    model = CRGModule(**BODY)
    frame = frames[0]
    points = _mixed_points(frame, 24).double()
    batch = query_batch(frame, points, model.offsets, body_offsets=model.body_offsets)
    v, c = frame.num_views, 16
    assert batch.x.shape == (24 * v, c * 7)
    # The first 5 blocks are the ring descriptor, unchanged by the body offsets.
    plain = query_batch(frame, points, model.offsets)
    torch.testing.assert_close(batch.x[:, : 5 * c], plain.x)
    source = frame_features(frame)
    for m, offset in enumerate(model.body_offsets):
        pixels = project(points + offset, frame.cameras)  # [V, Q, 2]
        expected = source.sample(pixels.float()).transpose(0, 1).reshape(24 * v, c)
        # One projection of every body point rounds differently (~1e-13 px) from one per
        # offset; float32 exponents turn a pixel's last bit into up to ~1e-4 of a feature.
        torch.testing.assert_close(
            batch.x[:, (5 + m) * c : (6 + m) * c], expected, rtol=1e-3, atol=1e-5
        )
    assert batch.x[:, 5 * c :].abs().sum() > 0  # the people's evidence is found there
    # A query just in front of camera 0 whose offset point lies behind it reads 0 in view 0.
    cam = frame.cameras
    axis = cam.R[0, 2]  # the optical axis in world coordinates
    near = cam.center[0] + 100.0 * axis
    behind = query_batch(frame, near[None], model.offsets, body_offsets=(-300.0 * axis)[None])
    assert behind.mask[0] and behind.x[0, 5 * c :].eq(0).all()
    for bad in ([[0.0, 0.0, 0.0]], [[float("nan"), 0.0, 1.0]], [[1.0, 2.0]]):
        with pytest.raises(ValueError, match="body_offsets_mm"):
            CRGModule(body_offsets_mm=bad)


@pytest.mark.parametrize(
    "name", ["crg", "crg_official", "crg_fused", "crg_fused_seeds", "mlp_baseline"]
)
def test_configs_compose_and_instantiate(name):
    from hydra import compose, initialize_config_module
    from hydra.utils import instantiate

    with initialize_config_module(config_module="mvgnn.conf", version_base="1.3"):
        cfg = compose("train", overrides=[f"model={name}"])
    model = instantiate(cfg.model)
    assert type(model) is CRGModule  # the MLP-Baseline too: another net, the same system
    net = MLPBaselineNet if name == "mlp_baseline" else CRGNet
    assert type(model.net) is net
    assert model.search_settings.mode == ("official" if name == "crg_official" else "paper")
    if name.startswith("crg_fused"):  # as many reads a view as the paper's 17, so the same cost
        assert model.offsets.shape[0] + model.body_offsets.shape[0] == 18
        assert model.net.view_mean is not None
    assert model.seed_sampling["fraction"] == (0.25 if name == "crg_fused_seeds" else 0.0)
    optimizer = model.configure_optimizers()
    assert isinstance(optimizer, torch.optim.Adam)
    assert optimizer.param_groups[0]["lr"] == pytest.approx(1e-4)
