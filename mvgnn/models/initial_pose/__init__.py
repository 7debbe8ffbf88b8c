"""Initial 3D poses of localised people (the first stage of paper section 3.4).

:class:`TriangulationPoseEstimator` is the learning-free estimator. It has two ways to the
joints of a person centre:

* **From parsed 2D people**, where the evidence has them (``Evidence2D.keypoint_group``,
  e.g. the PAF parse of real OpenPose detections, :mod:`mvgnn.data.paf_parse`). The centres
  are first put back on the people the 2D centres support (:func:`_centre_clusters`: a
  matcher's centre can be pulled far off by one wrong view in its cluster); each centre
  takes, per view, the 2D person whose centre lies nearest its projection, every joint is
  triangulated from those people robustly (pair-of-views hypotheses, inliers within
  ``inlier_mm``, a confidence-weighted DLT on the inliers: outlier views are dropped); then
  each centre takes, per view, the 2D person nearest the projection of that first pose and
  the joints are triangulated again. A 2D person belongs to one 3D person.
* **From the candidates one by one** (evidence without groups, e.g. synthetic scenes, and
  the joints the first way finds in fewer than two views): every (pair of views, candidate
  in each) near the person is a hypothesis; the one whose point reprojects within
  ``threshold_px`` of a candidate in the most views (each weighted by the candidate's score
  and by ``1 - distance / threshold_px``), within ``reach_mm`` of the centre, wins, and is
  refitted by a score-weighted DLT on those inlier candidates. People claim joints
  greedily, best hypothesis first (ties go to the person whose centre is nearer), and a
  candidate goes to one person only. All hypotheses of a frame are scored in one batched
  computation.

:func:`complete_poses` fills the joints an estimator did not find, for scorers that need
complete poses. The volumetric regressor and the heatmap-fusion estimator join
this modu

The package's modules: :mod:`~mvgnn.models.initial_pose.records` (:class:`InitialPoses`,
:func:`complete_poses`), :mod:`~mvgnn.models.initial_pose.people` (the way from parsed 2D
people) and :mod:`~mvgnn.models.initial_pose.triangulation` (the estimator).
"""

from mvgnn.models.initial_pose.records import InitialPoses, complete_poses
from mvgnn.models.initial_pose.triangulation import TriangulationPoseEstimator

__all__ = ["InitialPoses", "TriangulationPoseEstimator", "complete_poses"]
