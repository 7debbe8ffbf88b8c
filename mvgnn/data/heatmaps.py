"""2D heatmaps of the keypoint and centre candidates: rendered on a grid, or evaluated
analytically at the query pixels.

Both give the same function of the pixel ``u`` (px) for channel ``c`` of view ``v``
(channels ``0..14`` = the :data:`canonical15 <mvgnn.skeletons>` joints, ``15`` = the person
centre, the hip_centre candidates of :attr:`Evidence2D.centres`)::

    H[v, c](u) = max over the candidates k of (v, c) of  s_k * exp(-|u - p_k|^2 / (2 sigma_k^2))

with ``p_k`` the candidate's pixel, ``s_k`` its score (clamped to [0, 1]) and ``sigma_k`` a
per-candidate width in image pixels (:class:`SigmaRule`). This is VoxelPose's input heatmap
(``lib/dataset/*_synthetic.py::generate_input_heatmap``: a Gaussian per joint, max over the
people, times a score) without its two quantisations: the Gaussian is centred on the exact
sub-pixel position (VoxelPose rounds it down to a heatmap cell) and it is not cut at
3 sigma (that cut changes values by up to ``exp(-4.5) = 0.011``), only where it falls below
``exp(-30)`` (:data:`EXPONENT_CUTOFF`).

* :func:`render_heatmaps` rasterises ``H`` at the cell centres of a ``stride``-times coarser
  grid and returns :class:`~mvgnn.data.features.FeatureMaps` (bilinear sampling);
* :class:`AnalyticHeatmaps` evaluates ``H`` at the query pixels themselves (the fast path:
  no grid, no rasterisation error): a :class:`~mvgnn.data.features.FeatureSource`.

Inside the grid the two differ by the bilinear interpolation error only: for one Gaussian,
``|I H - H| <= s (h_x^2 + h_y^2) / (8 sigma^2)`` with ``(h_x, h_y)`` the cell size in px
(the second derivative of a Gaussian is at most ``s / sigma^2``); the max over several
candidates keeps that bound from below (``I max >= max I``) and is bounded above by the
Lipschitz constant ``max_k s_k exp(-1/2) / sigma_k`` times the cell diagonal (at the ridges
where two Gaussians meet). See tests/data/test_heatmaps.py and experiments/bench_evidence.py.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import torch
import torch.nn.functional as F
from torch import Tensor

from mvgnn.data.features import FeatureMaps, query_layout
from mvgnn.data.frame import Evidence2D, ranks_in_groups
from mvgnn.skeletons import get_skeleton

__all__ = [
    "CENTRE_CHANNEL",
    "EXPONENT_CUTOFF",
    "NUM_CHANNELS",
    "AnalyticHeatmaps",
    "SigmaRule",
    "candidate_sigmas",
    "cut_exp",
    "render_heatmaps",
]

#: Channels of the heatmaps: the 15 canonical joints, then the person centre.
NUM_JOINTS = 15
CENTRE_CHANNEL = NUM_JOINTS
NUM_CHANNELS = NUM_JOINTS + 1

# VoxelPose: SIGMA = 3 heatmap px at stride 4, scaled by sqrt(2 * clip(e^2, 96^2/4, 4 * 96^2)
# / 96^2) for a person of extent e heatmap px: 3 * sqrt(2) * 4 = 16.97 image px for a person
# 96 * 4 = 384 image px tall (or wide), between half and twice that.
VOXELPOSE_SIGMA_PX = 12.0 * math.sqrt(2.0)
VOXELPOSE_EXTENT_PX = 384.0

# Elements of one chunk of the [chunk, h w] intermediate of a render: bounds the memory at
# 64 MB whatever the frame holds.
_CHUNK_ELEMENTS = 1 << 23
# ... and of the [V, 16 Kmax, chunk] exponents of an analytic sample: 2 MB, so that the
# product and the max over candidates that reads it stay in cache (1.2-1.4x faster CRG
# than 64 MB chunks, round-robin on this 2-core machine).
_SAMPLE_CHUNK_ELEMENTS = 1 << 18

#: The most candidates of one (view, channel) that :meth:`AnalyticHeatmaps.sample_reads`
#: compiles for (the table padded to a multiple of 4 slots, so at most 4 compiled shapes);
#: a frame with more (a crowd) is read by the eager path.
COMPILED_MAX_CANDIDATES = 16

#: A Gaussian is cut to 0 where its exponent falls below -EXPONENT_CUTOFF (exp(-30) = 9e-14,
#: at 7.7 sigma): far below any feature's resolution, and it keeps ``exp`` off its
#: underflow path, which is ~50x slower on CPUs (the bulk of the query-candidate pairs of a
#: frame lie there). Rendering cuts each axis' factor, the analytic path the sum, so the
#: two supports differ (square vs disc) by values under exp(-30).
EXPONENT_CUTOFF = 30.0
# The lifted exponent of a padding slot or a zero-score candidate: far below the cut, finite
# so that gradients stay finite (0 * inf would be NaN).
_NEVER = -1e30
# Where a query outside its image is moved (px from the image centre): its exponents are
# below -1e4 for any sigma under 5,000 px.
_FAR_PX = 1e6


# What a cut exponential reads 0 below: exp(-EXPONENT_CUTOFF), with a margin over the rounding
# of a float32 exp (exponents within 1e-3 above the cut read 0 too: values under 9.4e-14).
_CUT_VALUE = math.exp(-EXPONENT_CUTOFF) * (1.0 + 1e-3)


def cut_exp(exponent: Tensor, *, inplace: bool = False) -> Tensor:
    """``exp(exponent)``, 0 where ``exponent < -EXPONENT_CUTOFF`` (and within 1e-3 above it).

    Clamped to the cut, exponentiated, then thresholded at its value: ``exp`` never sees the
    exponents far below the cut (its underflow path, ~50x slower) nor ``-inf`` (slow too),
    and no boolean mask is built (a ``torch.where`` over one cost 4x the ``exp`` of a CRG
    frame's heatmap sample here). Differentiable; ``inplace`` overwrites ``exponent``.
    """
    if inplace:
        return F.threshold_(exponent.clamp_(min=-EXPONENT_CUTOFF).exp_(), _CUT_VALUE, 0.0)
    return F.threshold(exponent.clamp(min=-EXPONENT_CUTOFF).exp(), _CUT_VALUE, 0.0)


def _reads_kernel(
    x: Tensor,
    y: Tensor,
    log_score: Tensor,
    inv: Tensor,
    qx: Tensor,
    qy: Tensor,
    image_size: Tensor,
    reads: int,
) -> Tensor:
    """The compiled body of :meth:`AnalyticHeatmaps.sample_reads`: slot tables ``[V, 16,
    K]``, query pixels ``qx, qy [V, Q R]``, ``image_size [V, 2]`` -> ``[Q, V, R 16]``."""
    best = None
    for k in range(x.shape[2]):  # unrolled: element-wise code inductor vectorises
        dx, dy = qx[:, None] - x[:, :, k, None], qy[:, None] - y[:, :, k, None]
        exponent = log_score[:, :, k, None] - inv[:, :, k, None] * (dx * dx + dy * dy)
        best = exponent if best is None else torch.maximum(best, exponent)
    width, height = image_size[:, 0, None], image_size[:, 1, None]
    inside = (qx >= -0.5) & (qx <= width - 0.5) & (qy >= -0.5) & (qy <= height - 0.5)
    value = torch.where(inside[:, None], cut_exp(best), 0.0)  # NaN pixels read 0 too
    return query_layout(value, reads)


_COMPILED_READS = None


def _compiled_reads():
    """``torch.compile(_reads_kernel, dynamic=True)``, built at the first use."""
    global _COMPILED_READS
    if _COMPILED_READS is None:
        _COMPILED_READS = torch.compile(_reads_kernel, dynamic=True)
    return _COMPILED_READS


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


def _check_evidence(evidence: Evidence2D, func: str) -> None:
    if get_skeleton(evidence.joints).num_joints != NUM_JOINTS:
        raise ValueError(
            f"{func}: evidence joints {evidence.joints!r} has "
            f"{get_skeleton(evidence.joints).num_joints} joints, expected the 15 of canonical15"
        )
    if evidence.keypoint_joint.numel() and (
        evidence.keypoint_joint.min() < 0 or evidence.keypoint_joint.max() >= NUM_JOINTS
    ):
        raise ValueError(f"{func}: keypoint_joint outside 0..{NUM_JOINTS - 1}")


def _image_sizes(image_size, num_views: int, func: str) -> Tensor:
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


def _all_candidates(evidence: Evidence2D, rule: SigmaRule | None):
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


def render_heatmaps(
    evidence: Evidence2D,
    image_size: Tensor | tuple[int, int],
    *,
    stride: int = 4,
    sigma: SigmaRule | None = None,
    dtype: torch.dtype = torch.float32,
) -> FeatureMaps:
    """Heatmaps ``[V, 16, h, w]`` of the candidates, rendered at ``1 / stride`` resolution.

    Args:
        evidence: canonical15 evidence of ``V`` views.
        image_size: ``[V, 2]`` or ``[2]``: (width, height) px of each view's image.
        stride: image px per heatmap cell; ``h = ceil(max H / stride)``,
            ``w = ceil(max W / stride)``.
        sigma: the per-candidate width rule (:class:`SigmaRule`, VoxelPose's by default).
        dtype: of the maps.

    Cell ``(i, j)`` of view ``v`` holds ``H[v, c]`` at the image pixel where
    :class:`~mvgnn.data.features.FeatureMaps` puts that cell's centre, ``u = (j + 0.5) W_v
    / w - 0.5`` (``= stride j + (stride - 1) / 2`` when ``stride`` divides ``W_v``), so
    sampling the result reads ``H`` up to the bilinear interpolation error.
    """
    _check_evidence(evidence, "render_heatmaps")
    if int(stride) != stride or stride < 1:
        raise ValueError(f"render_heatmaps: stride {stride} must be a positive integer")
    num_views = evidence.num_views
    size = _image_sizes(image_size, num_views, "render_heatmaps")
    w = math.ceil(float(size[:, 0].max()) / stride)
    h = math.ceil(float(size[:, 1].max()) / stride)
    # Cell centres in each view's image px (FeatureMaps' alignment): [V, w] and [V, h].
    cols = (torch.arange(w, dtype=torch.float64) + 0.5) * (size[:, :1] / w) - 0.5
    rows = (torch.arange(h, dtype=torch.float64) + 0.5) * (size[:, 1:] / h) - 0.5
    xy, score, sig, view, channel = _all_candidates(evidence, sigma)
    maps = torch.zeros(num_views * NUM_CHANNELS, h * w, dtype=dtype)
    target = view * NUM_CHANNELS + channel
    chunk = max(1, _CHUNK_ELEMENTS // (h * w))
    for start in range(0, xy.shape[0], chunk):
        part = slice(start, start + chunk)
        inv = 1.0 / (2.0 * sig[part].to(torch.float64) ** 2)
        # exp(-(dx^2 + dy^2) / 2 s^2) = exp(-dx^2 / 2 s^2) exp(-dy^2 / 2 s^2): one row and
        # one column of exponentials per candidate, their outer product for the window.
        gx = cut_exp(-((cols[view[part]] - xy[part, :1]) ** 2) * inv[:, None])
        gy = cut_exp(-((rows[view[part]] - xy[part, 1:]) ** 2) * inv[:, None])
        gy = gy * score[part, None]
        blobs = (gy[:, :, None] * gx[:, None, :]).to(dtype).view(-1, h * w)  # [k, h w]
        maps.scatter_reduce_(0, target[part, None].expand(-1, h * w), blobs, "amax")
    return FeatureMaps(maps.view(num_views, NUM_CHANNELS, h, w), size.to(dtype))


class AnalyticHeatmaps:
    """The heatmaps ``H`` evaluated at query pixels straight from the candidates.

    A :class:`~mvgnn.data.features.FeatureSource` with the channels of
    :func:`render_heatmaps` (15 canonical joints + 1 centre) and no rasterisation: the
    candidates are held in a padded table ``[V, 16, Kmax]`` (position, score,
    ``1 / 2 sigma^2``; padding has score 0) and a query reads the max over its view's
    candidates of each channel (``amax`` over ``Kmax``).

    The exponent ``log s - |u - p|^2 / (2 sigma^2)`` is bilinear in the lifted query
    ``(u_x, u_y, |u|^2, 1)`` and the lifted candidate ``(p_x / sigma^2, p_y / sigma^2,
    -1 / (2 sigma^2), log s - |p|^2 / (2 sigma^2))``, so all exponents of a view come from one
    batched matrix product ``[16 Kmax, 4] x [4, N]``, then the max over each channel's
    candidates and one ``exp`` (cut below ``exp(-30)``, :data:`EXPONENT_CUTOFF`).
    Cost ``O(V N 16 Kmax)``, independent of the image size; differentiable with respect to
    the query pixels.

    The product runs in ``dtype``. Its terms are ``|u|^2 / (2 sigma^2)`` large and cancel, so
    pixels are taken relative to the centre of their image: inside a 1920 x 1080 image,
    float32 keeps a feature to 1.4e-3 of its value at sigma = 8.5 px and to 4e-4 (median
    3e-5) at the models' 17 px (``tests/data/test_heatmaps.py``), and runs the product
    3.6-7x faster than float64 on this CPU (a float64 ``bmm`` with an inner dimension of 4
    takes no fast path).

    Args:
        evidence: canonical15 evidence of ``V`` views.
        image_size: ``[V, 2]`` or ``[2]``: (width, height) px; a query outside the image
            (beyond the outer edges of its border pixels) reads 0.
        sigma: the per-candidate width rule (:class:`SigmaRule`).
        dtype: of the table, the exponents and the features.
    """

    def __init__(
        self,
        evidence: Evidence2D,
        image_size: Tensor | tuple[int, int],
        *,
        sigma: SigmaRule | None = None,
        dtype: torch.dtype = torch.float32,
    ):
        _check_evidence(evidence, "AnalyticHeatmaps")
        num_views = evidence.num_views
        self.num_views = num_views
        self.image_size = _image_sizes(image_size, num_views, "AnalyticHeatmaps").to(dtype)
        xy, score, sig, view, channel = _all_candidates(evidence, sigma)
        group = view * NUM_CHANNELS + channel
        slots = num_views * NUM_CHANNELS
        rank, counts = ranks_in_groups(group, slots)  # slot of each candidate in its group
        kmax = max(1, int(counts.max()) if group.numel() else 1)
        table = torch.zeros(slots, kmax, 4, dtype=torch.float64)
        table[group, rank] = torch.stack(
            [xy[:, 0], xy[:, 1], score, 1.0 / (2.0 * sig**2)], dim=1
        ).double()
        self.table = table.view(num_views, NUM_CHANNELS, kmax, 4).to(dtype)
        self.counts = counts.view(num_views, NUM_CHANNELS)
        # Pixels relative to the centre of their image keep the lifted terms small.
        self._origin = (0.5 * (_image_sizes(image_size, num_views, "AnalyticHeatmaps") - 1))[
            :, None, :
        ]  # [V, 1, 2] float64
        self._lifted = self._lift(table.view(num_views, -1, 4), self._origin).to(dtype)
        self._slots = None  # sample_reads' compiled tables, built at its first call

    @staticmethod
    def _lift(table: Tensor, origin: Tensor) -> Tensor:
        """``[V, L, 4]`` (x, y, s, 1 / 2 sigma^2) -> the lifted candidates ``[V, L, 4]`` in
        float64, their pixels taken relative to ``origin [V, 1, 2]``."""
        table = table.double()
        x, y = (table[..., :2] - origin.to(table.device)).unbind(-1)
        s, inv = table[..., 2], table[..., 3]
        last = torch.log(s.clamp(min=1e-300)) - inv * (x * x + y * y)
        last = torch.where(s > 0, last, torch.full_like(last, _NEVER))
        return torch.stack([2 * inv * x, 2 * inv * y, -inv, last], dim=-1)

    @property
    def num_channels(self) -> int:
        return NUM_CHANNELS

    @property
    def max_candidates(self) -> int:
        """``Kmax``: the most candidates of one (view, channel)."""
        return self.table.shape[2]

    def to(self, *args, **kwargs) -> AnalyticHeatmaps:
        """A copy on another device / dtype (``torch.Tensor.to`` arguments); a copy in
        float64 lifts the table again (the float32 lift would keep its rounding)."""
        out = object.__new__(AnalyticHeatmaps)
        out.num_views = self.num_views
        out.table = self.table.to(*args, **kwargs)
        device, dtype = out.table.device, out.table.dtype
        out.image_size = self.image_size.to(device=device, dtype=dtype)
        out.counts = self.counts.to(device=device)
        out._origin = self._origin.to(device=device)
        table = self.table.view(self.num_views, -1, 4)
        out._lifted = self._lift(table, self._origin).to(device=device, dtype=dtype)
        out._slots = None
        return out

    def sample(self, pixels: Tensor) -> Tensor:
        """``H`` at ``pixels [V, N, 2]`` (px) -> ``[V, N, 16]``; 0 outside the image."""
        return self.sample_channels_first(pixels).transpose(1, 2).contiguous()

    def sample_reads(self, pixels: Tensor, *, compiled: bool = False) -> Tensor:
        """``H`` at ``pixels [V, Q, R, 2]`` (px: ``R`` reads of each of ``Q`` queries in every
        view) in the layout of a query's node features: ``[Q, V, R 16]`` (read-major).

        ``compiled=True`` (float32 pixels; a frame of at most
        :data:`COMPILED_MAX_CANDIDATES` candidates a channel, else the eager path) runs a
        ``torch.compile`` kernel of the exponents ``log s - |u - p|^2 / (2 sigma^2)`` with
        the max over the padded candidate slots unrolled: element-wise work that inductor
        fuses with the ``exp`` and the transpose into the query layout, where the eager
        path writes and re-reads ``[V, 16 Kmax, N]`` products (2.2x faster at 486 queries
        of 18 reads, measured). Its exponents do not cancel (no lifted terms), so it is
        closer to the float64 values than the eager float32 path.
        """
        if pixels.dim() != 4 or pixels.shape[0] != self.num_views or pixels.shape[-1] != 2:
            raise ValueError(
                f"AnalyticHeatmaps.sample_reads: pixels has shape {tuple(pixels.shape)}, "
                f"expected [{self.num_views}, Q, R, 2]"
            )
        v, q, r = pixels.shape[:3]
        if (
            compiled
            and pixels.dtype == torch.float32
            and self.max_candidates <= COMPILED_MAX_CANDIDATES
        ):
            # Contiguous coordinates: strided ones made the kernel 5x slower (measured).
            qx, qy = (c.contiguous() for c in pixels.reshape(v, q * r, 2).unbind(-1))
            size = self.image_size.to(device=pixels.device, dtype=pixels.dtype)
            tables = [t.to(pixels.device) for t in self._slot_tables()]
            return _compiled_reads()(*tables, qx, qy, size, r)
        return query_layout(self.sample_channels_first(pixels.reshape(v, q * r, 2)), r)

    def _slot_tables(self) -> tuple[Tensor, Tensor, Tensor, Tensor]:
        """``x, y, log s, 1 / (2 sigma^2)``, each ``[V, 16, K4]`` float32 (``K4``: ``Kmax``
        rounded up to a multiple of 4, padding with ``log s`` far below the cut), built once."""
        if self._slots is None:
            kmax = self.max_candidates
            padded = torch.zeros(*self.table.shape[:2], -(-kmax // 4) * 4, 4, dtype=torch.float64)
            padded[:, :, :kmax] = self.table.double()
            x, y, score, inv = padded.unbind(-1)
            log_score = torch.where(score > 0, torch.log(score.clamp(min=1e-300)), _NEVER)
            self._slots = tuple(t.float().contiguous() for t in (x, y, log_score, inv))
        return self._slots

    def sample_channels_first(self, pixels: Tensor) -> Tensor:
        """:meth:`sample` as ``[V, 16, N]``, the layout the product and the max give."""
        if pixels.dim() != 3 or pixels.shape[0] != self.num_views or pixels.shape[-1] != 2:
            raise ValueError(
                f"AnalyticHeatmaps.sample: pixels has shape {tuple(pixels.shape)}, expected "
                f"[{self.num_views}, N, 2]"
            )
        lifted, origin = self._lifted, self._origin
        if lifted.device != pixels.device:
            lifted, origin = lifted.to(pixels.device), origin.to(pixels.device)
        dtype = torch.promote_types(pixels.dtype, self.table.dtype)
        size = self.image_size.to(device=pixels.device, dtype=pixels.dtype)
        inside = ((pixels >= -0.5) & (pixels <= size[:, None, :] - 0.5)).all(-1, keepdim=True)
        # A query outside its image moves far away, where every exponent is far below the
        # cut and reads 0 (NaN pixels too): no mask over the [V, 16, N] maxima.
        q = torch.where(inside, (pixels - origin.to(pixels.dtype)).to(lifted.dtype), _FAR_PX)
        qx, qy = q.unbind(-1)
        lifted_q = torch.stack([qx, qy, torch.addcmul(qx * qx, qy, qy), torch.ones_like(qx)], 1)
        v, kmax, n = self.num_views, self.max_candidates, pixels.shape[1]  # lifted_q [V, 4, N]
        chunk = max(1, _SAMPLE_CHUNK_ELEMENTS // (v * NUM_CHANNELS * kmax))
        # Without autograd the channel maxima go straight into one buffer: a list of small
        # parts between the freed chunks fragments glibc's heap (+600 MB over the 128,000
        # voxels of a volumetric detector's frame, measured).
        grad = torch.is_grad_enabled() and (pixels.requires_grad or lifted.requires_grad)
        best = None if grad else lifted_q.new_empty(v, NUM_CHANNELS, n)
        parts = []
        for start in range(0, n, chunk):
            exponent = torch.bmm(lifted, lifted_q[:, :, start : start + chunk])
            exponent = exponent.view(v, NUM_CHANNELS, kmax, -1)
            # exp is increasing: the max over a channel's candidates is exp of the largest
            # exponent, so one exp per channel instead of one per candidate.
            if best is None:
                parts.append(exponent.amax(dim=2))  # [V, 16, n]
            else:
                torch.amax(exponent, dim=2, out=best[:, :, start : start + chunk])
        if best is None:
            best = torch.cat(parts, dim=2) if parts else lifted_q.new_zeros(v, NUM_CHANNELS, 0)
        return cut_exp(best, inplace=not grad).to(dtype)
