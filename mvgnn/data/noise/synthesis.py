"""Synthetic 2D evidence drawn from a noise model: :func:`synthesize_evidence`, its true
candidates, false candidates and false persons (see :mod:`mvgnn.data.noise`).
"""

from __future__ import annotations

import numpy as np
import torch
from torch import Tensor

from mvgnn.data.frame import Evidence2D
from mvgnn.data.noise.model import (
    _MIN_DEPTH_MM,
    JOINTS,
    NUM_JOINTS,
    ROOT,
    DetectionNoiseModel,
)
from mvgnn.data.noise.occlusion import _image_mask, _project_np, occlusion_mask
from mvgnn.data.synthetic.visibility import visible_in_views
from mvgnn.geometry import Camera

__all__ = ["synthesize_evidence"]

# A generic standing person (canonical15, mm, floor at z = 0, facing +x, left = +y): the
# false-person template when a scene has nobody to copy and no pose pool is passed.
_STANDING_TEMPLATE = np.array(
    [
        [0, 0, 1450], [0, 0, 1640], [0, 0, 950],
        [0, 180, 1420], [0, 200, 1130], [0, 210, 860], [0, 100, 950], [0, 110, 510], [0, 110, 80],
        [0, -180, 1420], [0, -200, 1130], [0, -210, 860], [0, -100, 950], [0, -110, 510],
        [0, -110, 80],
    ],
    dtype=np.float64,
)  # fmt: skip


def _clip_to_image(pixels: np.ndarray, sizes: np.ndarray) -> np.ndarray:
    """Clip ``pixels [n, 2]`` into images ``sizes [n, 2]``: detectors report in-image pixels."""
    return np.clip(pixels, 0.0, sizes - 1.0)


def _beta(rng: np.random.Generator, mean, concentration: float, size) -> np.ndarray:
    mean = np.asarray(mean, dtype=np.float64)
    return rng.beta(mean * concentration, (1.0 - mean) * concentration, size=size)


def synthesize_evidence(
    poses: Tensor,
    cameras: Camera,
    model: DetectionNoiseModel,
    generator: np.random.Generator,
    *,
    false_person_poses: Tensor | None = None,
    groups: bool = True,
) -> Evidence2D:
    """Draw one frame of 2D evidence that a detector like ``model`` would give.

    Args:
        poses: ``[P, 15, 3]`` canonical15 ground-truth poses (mm, world); ``P`` may be 0.
        cameras: the rig camera ``[V]``.
        model: the noise parameters.
        generator: all randomness comes from it (same state, same evidence).
        false_person_poses: ``[M, 15, 3]`` poses (mm, z up) to draw false persons from, e.g.
            pose-bank samples; default: the scene's own poses, or a standing template when
            the scene is empty.
        groups: also give each candidate its 2D person (``keypoint_group``, ``centre_group``)
            as an ideal 2D parse would (the real Shelf parse, :mod:`mvgnn.data.paf_parse`, is
            99.2 % pure): a true candidate's person, a false person's own id, ``-1`` for the
            scattered false candidates. Draws nothing from ``generator``.

    Returns:
        :class:`Evidence2D` with ``joints="canonical15"``; candidates grouped by view, then
        joint, in random order within a group; ``keypoint_person`` = the index into
        ``poses`` of the person a candidate comes from, ``-1`` for false ones; centres = the
        ``hip_centre`` candidates (``centre_person`` likewise).
    """
    poses = torch.as_tensor(poses)
    if poses.dim() != 3 or tuple(poses.shape[1:]) != (NUM_JOINTS, 3):
        raise ValueError(
            f"synthesize_evidence: poses has shape {tuple(poses.shape)}, expected "
            f"[P, {NUM_JOINTS}, 3] ({JOINTS}, mm)"
        )
    if cameras.K.dim() != 3:
        raise ValueError(
            f"synthesize_evidence: cameras has batch shape {tuple(cameras.batch_shape)}, "
            "expected a rig camera [V]"
        )
    if not isinstance(generator, np.random.Generator):
        raise TypeError(
            f"synthesize_evidence: generator is a {type(generator).__name__}, expected a "
            "numpy.random.Generator"
        )
    rng = generator
    V, P = int(cameras.K.shape[0]), int(poses.shape[0])
    sizes = cameras.image_size.cpu().double().numpy()
    focal = ((cameras.K[:, 0, 0] + cameras.K[:, 1, 1]) / 2).cpu().double().numpy()

    if P:
        pixels, depth = _project_np(poses.to(cameras.dtype).reshape(P * NUM_JOINTS, 3), cameras)
        pixels = pixels.reshape(V, P, NUM_JOINTS, 2)
        depth = depth.reshape(V, P, NUM_JOINTS)
    else:
        pixels = np.zeros((V, 0, NUM_JOINTS, 2))
        depth = np.zeros((V, 0, NUM_JOINTS))
    visible = (depth > _MIN_DEPTH_MM) & _image_mask(pixels, sizes, model.truncation_margin_px)
    if P:
        # Far outside the field of view the distortion polynomial folds points back into the
        # image: a camera does not see them, and their pixels are no view of the joint.
        visible &= _in_field_of_view(poses.reshape(P * NUM_JOINTS, 3), cameras).reshape(
            V, P, NUM_JOINTS
        )

    detected_at = pixels
    if P and any(model.offset_mm):
        # Drawn only when the term is on, so that models without it keep their streams.
        offset = rng.standard_normal((P, NUM_JOINTS, 3)) * np.asarray(model.offset_mm)[:, None]
        moved = poses.double() + torch.from_numpy(offset)
        detected_at, _ = _project_np(moved.to(cameras.dtype).reshape(P * NUM_JOINTS, 3), cameras)
        detected_at = detected_at.reshape(V, P, NUM_JOINTS, 2)
    parts = [_true_candidates(pixels, depth, visible, sizes, focal, model, rng, detected_at)]
    parts.append(_false_candidates(pixels, visible, sizes, model, rng))
    if model.false_person_rate > 0:
        pool = false_person_poses if false_person_poses is not None else poses
        parts.append(_false_persons(pool, cameras, sizes, model, rng, first_group=P))
    xy, score, view, joint, person, group = (
        np.concatenate(col) for col in zip(*parts, strict=True)
    )

    # Shuffle first so that true candidates do not come before false ones in a group.
    order = rng.permutation(len(view))
    order = order[np.lexsort((joint[order], view[order]))]
    keypoints = torch.from_numpy(np.concatenate([xy[order], score[order, None]], axis=1))
    keypoints = keypoints.to(torch.float32)
    view_t = torch.from_numpy(view[order])
    joint_t = torch.from_numpy(joint[order])
    person_t = torch.from_numpy(person[order])
    group_t = torch.from_numpy(group[order]) if groups else None
    is_root = joint_t == ROOT
    return Evidence2D(
        keypoints=keypoints,
        keypoint_view=view_t,
        keypoint_joint=joint_t,
        centres=keypoints[is_root],
        centre_view=view_t[is_root],
        num_views=V,
        joints=JOINTS,
        keypoint_person=person_t,
        centre_person=person_t[is_root],
        keypoint_group=group_t,
        centre_group=None if group_t is None else group_t[is_root],
    )


def _in_field_of_view(points: Tensor, cameras: Camera) -> np.ndarray:
    """``[V, N]`` bool: world points ``[N, 3]`` (mm) inside each view's field of view (the
    sampler's rule, :func:`~mvgnn.data.synthetic.visible_in_views`, without a margin)."""
    return visible_in_views(points.to(cameras.dtype), cameras).numpy()


def _jitter_sigma(depth: np.ndarray, joint: np.ndarray, model: DetectionNoiseModel, px=None):
    """``px[joint]`` (default ``jitter_px``) scaled to each joint's depth."""
    ratio = np.maximum(depth, _MIN_DEPTH_MM) / model.reference_depth_mm
    px = model.jitter_px if px is None else px
    return np.asarray(px)[joint] * ratio**model.jitter_depth_exponent


def _true_candidates(pixels, depth, visible, sizes, focal, model, rng, detected_at=None):
    """True candidates of the visible joints: ``pixels [V, P, J, 2]`` (px) decide
    visibility and occlusion, ``detected_at`` (default ``pixels``; the joints moved by the
    shared 3D offset, projected) is where the per-view errors are added."""
    V, P, J = depth.shape
    detected_at = pixels if detected_at is None else detected_at
    occluded = occlusion_mask(pixels, depth, focal, model) & visible
    miss_u, lost_u, outlier_u = rng.random((3, V, P, J))
    detected = visible & (miss_u >= np.asarray(model.miss_rate))
    detected &= (rng.random((V, P)) >= model.person_miss_rate)[..., None]
    detected &= ~(occluded & (lost_u < model.occlusion_miss_rate))

    joint = np.broadcast_to(np.arange(J), (V, P, J))
    sigma = _jitter_sigma(depth, joint, model)
    sigma = sigma * np.where(outlier_u < model.outlier_rate, model.outlier_scale, 1.0)
    sigma = sigma * np.where(occluded, model.occlusion_jitter_scale, 1.0)
    noisy = detected_at + rng.standard_normal((V, P, J, 2)) * sigma[..., None]
    if any(model.bias_px):
        bias = _jitter_sigma(depth, joint, model, model.bias_px)
        angle = rng.random((V, P, J)) * (2 * np.pi)
        noisy += np.stack([np.cos(angle), np.sin(angle)], axis=-1) * bias[..., None]
    score = _beta(rng, model.true_score_mean, model.true_score_concentration, (V, P, J))
    score = score * np.where(occluded, model.occlusion_score_scale, 1.0)

    v, p, j = np.nonzero(detected)
    xy = _clip_to_image(noisy[v, p, j], sizes[v])
    return xy, score[v, p, j], v, j, p, p


def _false_candidates(pixels, visible, sizes, model, rng):
    V, P, J = visible.shape
    counts = rng.poisson(np.broadcast_to(np.asarray(model.false_rate), (V, J)))
    cell = np.repeat(np.arange(V * J), counts.ravel())
    view, joint = cell // J, cell % J
    n = len(cell)
    # Near candidates copy a visible joint (any person, any type) of the same view.
    per_view = visible.reshape(V, P * J).sum(1)
    offsets = np.concatenate([[0], np.cumsum(per_view)[:-1]])
    flat_visible = pixels.reshape(V, P * J, 2)[visible.reshape(V, P * J)]
    near = (rng.random(n) < model.false_near_fraction) & (per_view[view] > 0)
    pick = offsets[view] + np.floor(rng.random(n) * per_view[view]).astype(np.int64)
    anchor = flat_visible[np.where(near, pick, 0)] if len(flat_visible) else np.zeros((n, 2))
    near_xy = anchor + rng.standard_normal((n, 2)) * model.false_near_sigma_px
    uniform_xy = rng.random((n, 2)) * (sizes[view] - 1.0)
    xy = _clip_to_image(np.where(near[:, None], near_xy, uniform_xy), sizes[view])
    score = _beta(rng, model.false_score_mean, model.false_score_concentration, n)
    return xy, score, view, joint, np.full(n, -1, dtype=np.int64), np.full(n, -1, dtype=np.int64)


def _false_persons(pool, cameras, sizes, model, rng, first_group: int):
    V = sizes.shape[0]
    view = np.repeat(np.arange(V), rng.poisson(model.false_person_rate, V))
    n = len(view)
    empty = (np.zeros((0, 2)), np.zeros(0), np.zeros(0, np.int64), np.zeros(0, np.int64))
    if n == 0:
        return (*empty, np.zeros(0, np.int64), np.zeros(0, np.int64))
    pool = torch.as_tensor(pool).detach().cpu().double().numpy()
    pool = _STANDING_TEMPLATE[None] if pool.shape[0] == 0 else pool
    shape = pool[rng.integers(0, len(pool), n)]
    shape = shape - shape[:, ROOT : ROOT + 1]
    yaw = rng.random(n) * 2 * np.pi
    cos, sin = np.cos(yaw)[:, None], np.sin(yaw)[:, None]
    x, y = shape[..., 0], shape[..., 1]
    shape = np.stack([cos * x - sin * y, sin * x + cos * y, shape[..., 2]], axis=-1)

    # The root at a random pixel and distance; distortion is ignored (the pixel is random).
    root_px = rng.random((n, 2)) * (sizes[view] - 1.0)
    distance = rng.uniform(model.false_person_min_depth_mm, model.false_person_max_depth_mm, n)
    K = cameras.K.detach().cpu().double().numpy()[view]
    R = cameras.R.detach().cpu().double().numpy()[view]
    t = cameras.t.detach().cpu().double().numpy()[view]
    ray = np.linalg.solve(K, np.concatenate([root_px, np.ones((n, 1))], axis=1)[..., None])[..., 0]
    ray *= (distance / np.linalg.norm(ray, axis=1))[:, None]
    root = np.einsum("nji,nj->ni", R, ray - t)  # R^T (x_cam - t)
    cams = cameras[torch.from_numpy(view)]
    points = torch.from_numpy(shape + root[:, None]).to(cams.dtype)  # [n, J, 3]
    pixels, depth = _project_np(points, cams)  # [n, J, 2], [n, J]

    J = NUM_JOINTS
    keep = (depth > _MIN_DEPTH_MM) & _image_mask(pixels, sizes[view], model.truncation_margin_px)
    seen = _in_field_of_view(points.reshape(n * NUM_JOINTS, 3), cameras)  # [V, n J]
    keep &= seen[view[:, None], np.arange(n * NUM_JOINTS).reshape(n, NUM_JOINTS)]
    keep &= rng.random((n, J)) < model.false_person_joint_rate
    joint = np.broadcast_to(np.arange(J), (n, J))
    sigma = _jitter_sigma(depth, joint, model)
    noisy = pixels + rng.standard_normal((n, J, 2)) * sigma[..., None]
    score = _beta(rng, model.true_score_mean, model.true_score_concentration, (n, J))
    f, j = np.nonzero(keep)
    xy = _clip_to_image(noisy[f, j], sizes[view[f]])
    # No ground-truth person; as a 2D person each false one is its own, numbered after the
    # scene's people.
    none = np.full(len(f), -1, dtype=np.int64)
    return xy, score[f, j], view[f], j, none, first_group + f
