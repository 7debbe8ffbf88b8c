"""The heatmaps evaluated at the query pixels themselves: :class:`AnalyticHeatmaps` (a
:class:`~mvgnn.data.features.FeatureSource`), its eager reads and their compiled kernel (see
:mod:`mvgnn.data.heatmaps`).
"""

from __future__ import annotations

import torch
from torch import Tensor

from mvgnn.data.features import query_layout
from mvgnn.data.frame import Evidence2D, ranks_in_groups
from mvgnn.data.heatmaps import candidates as heatmap_candidates
from mvgnn.data.heatmaps.candidates import NUM_CHANNELS, SigmaRule, cut_exp

# ... and of the [V, 16 Kmax, chunk] exponents of an analytic sample: 2 MB, so that the
# product and the max over candidates that reads it stay in cache (64 MB chunks measured
# slower, round-robin on a 2-core machine).
_SAMPLE_CHUNK_ELEMENTS = 1 << 18

#: The most candidates of one (view, channel) that :meth:`AnalyticHeatmaps.sample_reads`
#: compiles for (the table padded to a multiple of 4 slots, so at most 4 compiled shapes);
#: a frame with more (a crowd) is read by the eager path.
COMPILED_MAX_CANDIDATES = 16
# The lifted exponent of a padding slot or a zero-score candidate: far below the cut, finite
# so that gradients stay finite (0 * inf would be NaN).
_NEVER = -1e30
# Where a query outside its image is moved (px from the image centre): its exponents are
# below -1e4 for any sigma under 5,000 px.
_FAR_PX = 1e6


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
    3e-5) at the models' 17 px (``tests/data/test_heatmaps.py``), and runs the product on
    the fast path (a float64 ``bmm`` with an inner dimension of 4 takes none).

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
        heatmap_candidates.check_evidence(evidence, "AnalyticHeatmaps")
        num_views = evidence.num_views
        self.num_views = num_views
        self.image_size = heatmap_candidates.image_sizes(
            image_size, num_views, "AnalyticHeatmaps"
        ).to(dtype)
        xy, score, sig, view, channel = heatmap_candidates.all_candidates(evidence, sigma)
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
        self._origin = (
            0.5 * (heatmap_candidates.image_sizes(image_size, num_views, "AnalyticHeatmaps") - 1)
        )[:, None, :]  # [V, 1, 2] float64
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
        path writes and re-reads ``[V, 16 Kmax, N]`` products (the compiled chain's times:
        ``experiments/results/bench.md``). Its exponents do not cancel (no lifted terms), so
        it is closer to the float64 values than the eager float32 path.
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
            # Contiguous coordinates: the kernel's loads vectorise only over those.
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
