"""What both heatmap paths share: the channels, the Gaussian's cut (:func:`cut_exp`), the
width of each candidate's Gaussian (:class:`SigmaRule`, :func:`candidate_sigmas`) and the
candidates of a frame's evidence as one table (see :mod:`mvgnn.data.heatmaps`).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import torch
import torch.nn.functional as F
from torch import Tensor

from mvgnn.data.frame import Evidence2D
from mvgnn.skeletons import get_skeleton

#: Channels of the heatmaps: the 15 canonical joints, then the person centre.
NUM_JOINTS = 15
CENTRE_CHANNEL = NUM_JOINTS
NUM_CHANNELS = NUM_JOINTS + 1

# VoxelPose: SIGMA = 3 heatmap px at stride 4, scaled by sqrt(2 * clip(e^2, 96^2/4, 4 * 96^2)
# / 96^2) for a person of extent e heatmap px: 3 * sqrt(2) * 4 = 16.97 image px for a person
# 96 * 4 = 384 image px tall (or wide), between half and twice that.
VOXELPOSE_SIGMA_PX = 12.0 * math.sqrt(2.0)
VOXELPOSE_EXTENT_PX = 384.0
#: A Gaussian is cut to 0 where its exponent falls below -EXPONENT_CUTOFF (exp(-30) = 9e-14,
#: at 7.7 sigma): far below any feature's resolution, and it keeps ``exp`` off its
#: underflow path, slow on CPUs (the bulk of the query-candidate pairs of a frame lie
#: there). Rendering cuts each axis' factor, the analytic path the sum, so the
#: two supports differ (square vs disc) by values under exp(-30).
EXPONENT_CUTOFF = 30.0


# What a cut exponential reads 0 below: exp(-EXPONENT_CUTOFF), with a margin over the rounding
# of a float32 exp (exponents within 1e-3 above the cut read 0 too: values under 9.4e-14).
_CUT_VALUE = math.exp(-EXPONENT_CUTOFF) * (1.0 + 1e-3)


def cut_exp(exponent: Tensor, *, inplace: bool = False) -> Tensor:
    """``exp(exponent)``, 0 where ``exponent < -EXPONENT_CUTOFF`` (and within 1e-3 above it).

    Clamped to the cut, exponentiated, then thresholded at its value: ``exp`` never sees the
    exponents far below the cut (its slow underflow path) nor ``-inf`` (slow too), and no
    boolean mask is built (a ``torch.where`` over one would cost more than the ``exp``
    itself). Differentiable; ``inplace`` overwrites ``exponent``.
    """
    if inplace:
        return F.threshold_(exponent.clamp_(min=-EXPONENT_CUTOFF).exp_(), _CUT_VALUE, 0.0)
    return F.threshold(exponent.clamp(min=-EXPONENT_CUTOFF).exp(), _CUT_VALUE, 0.0)


@dataclass(frozen=True)
class SigmaRule:
    """The scale-adaptive Gaussian width of a candidate (image px), VoxelPose's rule.

    A candidate that belongs to a person (``keypoint_person`` / ``centre_person`` >= 0, as
    synthetic evidence has; or, where that is unknown, ``extras["keypoint_group"]`` /
    ``extras["centre_group"]`` >= 0, e.g. the detection index of a COCO top-down pose) gets
    ``sigma_px * clip(extent / reference_extent_px, min_scale, max_scale)``, where
    ``extent`` is the larger side of the bounding box of that person's candidates in that
    view (its apparent size: it shrinks with depth). A candidate of no known person (a real
    OpenPose candidate before grouping, a false positive) gets ``default_px`` (``sigma_px``
    when ``None``): a real detection has no depth and no group, so no size estimate is
    attempted. ``adaptive=False`` gives every candidate ``default_px``. A source that knows
    better passes ``extras["keypoint_sigma"] [K]`` and ``extras["centre_sigma"] [C]`` (px),
    which take precedence over this rule.

    All fields are plain values (Hydra-friendly).
    """

    sigma_px: float = VOXELPOSE_SIGMA_PX
    reference_extent_px: float = VOXELPOSE_EXTENT_PX
    min_scale: float = 0.5
    max_scale: float = 2.0
    default_px: float | None = None
    adaptive: bool = True

    def __post_init__(self) -> None:
        if not (self.sigma_px > 0 and self.reference_extent_px > 0):
            raise ValueError(
                f"SigmaRule: sigma_px {self.sigma_px} and reference_extent_px "
                f"{self.reference_extent_px} must be positive"
            )
        if not 0 < self.min_scale <= self.max_scale:
            raise ValueError(
                f"SigmaRule: expected 0 < min_scale <= max_scale, got {self.min_scale}, "
                f"{self.max_scale}"
            )
        if self.default_px is not None and not self.default_px > 0:
            raise ValueError(f"SigmaRule: default_px {self.default_px} must be positive")

    @property
    def fallback_px(self) -> float:
        return self.sigma_px if self.default_px is None else self.default_px

    @classmethod
    def from_dict(cls, values: dict) -> SigmaRule:
        return cls(**values)

    def to_dict(self) -> dict:
        return asdict(self)


def check_evidence(evidence: Evidence2D, func: str) -> None:
    if get_skeleton(evidence.joints).num_joints != NUM_JOINTS:
        raise ValueError(
            f"{func}: evidence joints {evidence.joints!r} has "
            f"{get_skeleton(evidence.joints).num_joints} joints, expected the 15 of canonical15"
        )
    if evidence.keypoint_joint.numel() and (
        evidence.keypoint_joint.min() < 0 or evidence.keypoint_joint.max() >= NUM_JOINTS
    ):
        raise ValueError(f"{func}: keypoint_joint outside 0..{NUM_JOINTS - 1}")


def image_sizes(image_size, num_views: int, func: str) -> Tensor:
    """``[V, 2]`` float64 (width, height) px from ``[V, 2]`` or ``[2]``."""
    size = torch.as_tensor(image_size, dtype=torch.float64).cpu()
    if size.shape == (2,):
        size = size.expand(num_views, 2)
    if size.shape != (num_views, 2):
        raise ValueError(
            f"{func}: image_size has shape {tuple(size.shape)}, expected [{num_views}, 2] "
            "or [2] (width, height) px"
        )
    if not bool((size > 0).all()):
        raise ValueError(f"{func}: image_size must be positive, got {size.tolist()}")
    return size.contiguous()


def _groups(evidence: Evidence2D, which: str) -> Tensor | None:
    person = evidence.keypoint_person if which == "keypoint" else evidence.centre_person
    if person is not None:
        return person.long()
    group = evidence.extras.get(f"{which}_group")
    return None if group is None else torch.as_tensor(group, dtype=torch.long)


def candidate_sigmas(evidence: Evidence2D, rule: SigmaRule | None = None) -> tuple[Tensor, Tensor]:
    """The Gaussian width (px) of every keypoint ``[K]`` and centre ``[C]`` candidate.

    See :class:`SigmaRule` for the rule and the precedence of ``extras``.
    """
    rule = SigmaRule() if rule is None else rule
    k, c = evidence.keypoints.shape[0], evidence.centres.shape[0]
    dtype = evidence.keypoints.dtype if evidence.keypoints.is_floating_point() else torch.float32
    given_k = evidence.extras.get("keypoint_sigma")
    given_c = evidence.extras.get("centre_sigma")
    if given_k is not None and given_c is not None:
        return (
            torch.as_tensor(given_k, dtype=dtype).reshape(k),
            torch.as_tensor(given_c, dtype=dtype).reshape(c),
        )
    sigma_k = torch.full((k,), rule.fallback_px, dtype=dtype)
    sigma_c = torch.full((c,), rule.fallback_px, dtype=dtype)
    groups_k, groups_c = _groups(evidence, "keypoint"), _groups(evidence, "centre")
    if rule.adaptive and groups_k is not None and k:
        num_groups = int(groups_k.max()) + 1
        if num_groups > 0:
            # One slot per (view, person): the bounding box of its keypoint candidates.
            known = groups_k >= 0
            slot = evidence.keypoint_view.long() * num_groups + groups_k.clamp(min=0)
            slots = evidence.num_views * num_groups
            xy = evidence.keypoints[:, :2].to(dtype)
            lo = torch.full((slots, 2), math.inf, dtype=dtype)
            hi = torch.full((slots, 2), -math.inf, dtype=dtype)
            idx = slot[known, None].expand(-1, 2)
            lo.scatter_reduce_(0, idx, xy[known], "amin")
            hi.scatter_reduce_(0, idx, xy[known], "amax")
            extent = (hi - lo).amax(dim=1)  # -inf for an empty slot
            scale = (extent / rule.reference_extent_px).clamp(rule.min_scale, rule.max_scale)
            slot_sigma = torch.where(
                torch.isfinite(extent), rule.sigma_px * scale, torch.full_like(extent, math.nan)
            )
            picked = slot_sigma[slot]
            use = known & torch.isfinite(picked)
            sigma_k = torch.where(use, picked, sigma_k)
            if groups_c is not None and c:
                known_c = (groups_c >= 0) & (groups_c < num_groups)
                slot_c = evidence.centre_view.long() * num_groups + groups_c.clamp(
                    0, num_groups - 1
                )
                picked_c = slot_sigma[slot_c]
                sigma_c = torch.where(known_c & torch.isfinite(picked_c), picked_c, sigma_c)
    if given_k is not None:
        sigma_k = torch.as_tensor(given_k, dtype=dtype).reshape(k)
    if given_c is not None:
        sigma_c = torch.as_tensor(given_c, dtype=dtype).reshape(c)
    if (sigma_k <= 0).any() or (sigma_c <= 0).any():
        raise ValueError("candidate_sigmas: a candidate sigma is not positive")
    return sigma_k, sigma_c


def all_candidates(evidence: Evidence2D, rule: SigmaRule | None):
    """Keypoints and centres as one table: ``xy [K + C, 2]``, ``score``, ``sigma``, ``view``,
    ``channel`` (the centres in channel 15)."""
    sigma_k, sigma_c = candidate_sigmas(evidence, rule)
    dtype = sigma_k.dtype
    xy = torch.cat([evidence.keypoints[:, :2], evidence.centres[:, :2]]).to(dtype)
    score = torch.cat([evidence.keypoints[:, 2], evidence.centres[:, 2]]).to(dtype).clamp(0, 1)
    view = torch.cat([evidence.keypoint_view, evidence.centre_view]).long()
    channel = torch.cat(
        [
            evidence.keypoint_joint.long(),
            torch.full_like(evidence.centre_view, CENTRE_CHANNEL, dtype=torch.long),
        ]
    )
    return xy, score, torch.cat([sigma_k, sigma_c]), view, channel
