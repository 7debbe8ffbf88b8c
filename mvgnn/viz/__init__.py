"""PNG pictures of a frame, its estimates and a training run (and, when it lands, the
interactive viewer's recording).

* :func:`plot_scene`: the capture space in 3D (cameras, capture box, estimated skeletons and
  the ground truth), z up, millimetres;
* :func:`plot_views`: one panel per camera image: the 2D evidence (candidates or heatmaps)
  with the estimated and true skeletons reprojected into it, pixels;
* :func:`plot_found`: the two pictures above of one frame's result;
* :func:`plot_training_curves`: the metrics of a Lightning ``CSVLogger`` run against the
  training step.

Person ``k`` has colour :func:`person_colour` ``(k)`` in every picture; the ground truth is
black. The figures are made with :class:`matplotlib.figure.Figure` on the Agg canvas (no
pyplot: no global figure state, no GUI backend, safe in threads), and matplotlib is imported
inside the functions so that importing this package (the CLI does) stays cheap. Each PNG is
written to a temporary file beside the target and moved onto it, so a failure never leaves a
half-written picture; every input is checked before anything is drawn or written.
"""

from mvgnn.viz.common import PERSON_COLOURS, TRUTH_COLOUR, person_colour
from mvgnn.viz.curves import plot_training_curves
from mvgnn.viz.found import plot_found
from mvgnn.viz.scene import plot_scene
from mvgnn.viz.views import EVIDENCE_MODES, plot_views

__all__ = [
    "EVIDENCE_MODES",
    "PERSON_COLOURS",
    "TRUTH_COLOUR",
    "person_colour",
    "plot_found",
    "plot_scene",
    "plot_training_curves",
    "plot_views",
]
