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

The package's modules: :mod:`~mvgnn.data.heatmaps.candidates` (the channels, the cut, the
widths, the candidate table), :mod:`~mvgnn.data.heatmaps.render` (:func:`render_heatmaps`)
and :mod:`~mvgnn.data.heatmaps.analytic` (:class:`AnalyticHeatmaps`).
"""

from mvgnn.data.heatmaps.analytic import COMPILED_MAX_CANDIDATES, AnalyticHeatmaps
from mvgnn.data.heatmaps.candidates import (
    CENTRE_CHANNEL,
    EXPONENT_CUTOFF,
    NUM_CHANNELS,
    NUM_JOINTS,
    VOXELPOSE_EXTENT_PX,
    VOXELPOSE_SIGMA_PX,
    SigmaRule,
    candidate_sigmas,
    cut_exp,
)
from mvgnn.data.heatmaps.render import render_heatmaps

__all__ = [
    "CENTRE_CHANNEL",
    "COMPILED_MAX_CANDIDATES",
    "EXPONENT_CUTOFF",
    "NUM_CHANNELS",
    "NUM_JOINTS",
    "VOXELPOSE_EXTENT_PX",
    "VOXELPOSE_SIGMA_PX",
    "AnalyticHeatmaps",
    "SigmaRule",
    "candidate_sigmas",
    "cut_exp",
    "render_heatmaps",
]
