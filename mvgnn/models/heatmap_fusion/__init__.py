"""The learning-free heatmap-fusion estimator of initial poses.

For each person and joint, a cubic lattice is projected into every view; a lattice point
``X`` scores ``sum over the views that see X of H[v, j](pi_v X)`` (a view sees ``X`` when
``X`` lies in front of it and projects inside its image), the joint's heatmap at ``X``'s
projection: a Gaussian of width ``sigma_px`` per candidate times its score, max over the
person's candidates, as :mod:`mvgnn.data.heatmaps` defines it. Less ``reach_weight`` times
the distance from the cube's centre over its half side: a prior that, of two peaks, prefers
the one where the skeleton expects the joint. The best point becomes the centre of a lattice
``shrink`` times smaller, ``levels`` times; the last level's argmax, or a soft-argmax over
its 3 x 3 x 3 neighbourhood, is the joint. A view supports the optimum when one of the
person's candidates lies within ``support_sigmas`` sigma of its projection; a joint with
fewer than ``min_views`` supporting views is not found (NaN). With the default
``min_views=1`` a joint seen in one view only lies on that view's ray, where the prior puts
it (nearest the parent), with a low confidence: NaN only where no view has evidence for it.

Where the lattices lie (``search``): ``"tree"`` searches the joints stage by stage down the
kinematic tree from the hip centre, each in a cube around its parent's estimate, reaching
``bone_mm`` further per missing ancestor (the root in a cube of side ``root_side_mm`` around
the centre); ``"centre"`` searches every joint at once in a cube of side ``side_mm`` around
the centre.

Exclusivity (``assignment``), a 2D candidate explains one person's joint only:

* ``"claim"`` (default): a candidate may explain the people whose centres project within
  ``share_ratio`` times the nearest person's distance of it (pixel distances scaled by the
  centre's depth into mm, ``|du| z / f``, within ``radius_mm``). All queries (person,
  joint) search at once; where two found optima share supporting candidates, the better
  (higher objective) claims its supporters and the other searches again without them, until
  no conflict is left. This resolves what the nearest centre cannot: a person standing
  behind another in one view, whose centre projects onto the other's arm there.
* ``"nearest"``: each candidate goes to the person whose centre (then, with
  ``reassign_passes``, whose estimate of the candidate's joint, or where not found its
  nearest found ancestor's) projects nearest.
* ``"none"``: every candidate within ``radius_mm`` is every person's: two people close
  together then take the same arm, whose heatmap peaks there for both.

Each query's heatmaps are evaluated from its own candidates only (not the shared heatmaps
of :func:`~mvgnn.models.descriptors.frame_features`), in flat tables: all queries of a
stage, their lattice points, views and candidates are one batched computation; python loops
run over stages, lattice levels and claim rounds only. See experiments/compare_initial_poses.py
and experiments/results/initial_poses.md for the measured choices.

The package's rooms: :mod:`~mvgnn.models.heatmap_fusion.estimator`
(:class:`HeatmapFusionPoseEstimator`: its settings, exclusivity, the claim rounds and the
passes down the tree of :func:`tree_stages`) and :mod:`~mvgnn.models.heatmap_fusion.lattice`
(:class:`LatticeSearch`: the flat tables, the fused heatmaps, the coarse-to-fine search and
each optimum's support).
"""

from mvgnn.models.heatmap_fusion.estimator import (
    ASSIGNMENTS,
    FINALS,
    SEARCHES,
    HeatmapFusionPoseEstimator,
    tree_stages,
)
from mvgnn.models.heatmap_fusion.lattice import LatticeSearch

__all__ = [
    "ASSIGNMENTS",
    "FINALS",
    "SEARCHES",
    "HeatmapFusionPoseEstimator",
    "LatticeSearch",
    "tree_stages",
]
