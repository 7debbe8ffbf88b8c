"""PRG, the pose regression graph (paper section 3.4 and appendix figure (c)).

An initial 3D pose of a person, projected into the ``V`` views, gives a graph with a node per
(joint, view): single-view skeleton edges and cross-view same-joint edges, with the one-hot
edge type as the EdgeConv-E edge attribute (:func:`~mvgnn.data.graphs.pose_graphs`). A node
holds what its view says around the joint's projection: the evidence descriptor (16 heatmap
channels at the pixel and at ring offsets around it), the one-hot joint type and the
normalised initial xyz, each through one FC, concatenated. Two residual EdgeConv-E layers pass
messages over the whole graph; a max-pool over the views coarsens it to the skeleton; three
residual EdgeConv-E layers pass messages along the limbs; one MLP regresses each joint's 3D
offset (mm, world) and a parallel MLP its confidence.

Two inputs go beyond the paper, each switchable by its width in the network
(``net.prior_embed`` and ``net.camera_embed``; 0: off):

* the prior: the initial estimator's per-joint confidence and whether it found the
  joint at all (a missing joint starts at its nearest found joint, see
  :func:`fill_missing_joints`), so the network can tell a measured joint from a guess.
* the camera: per node, the world directions of its view's image x and y axes and the
  view's mm per pixel at the joint's depth. An image displacement (what the descriptor sees)
  only becomes a 3D offset through the camera; without this, a max-pool over views that do
  not know which camera they are cannot say which way to move a joint.

Views where a joint falls outside the image or behind the camera are masked: such a node sends
no message and is left out of the pool. Nothing depends on the number of views, so a PRG
trained on 5 cameras runs on 3.

:class:`PRGNet` is the network; :class:`PRGModule` the Lightning system: initial poses from a
chosen estimator (:mod:`mvgnn.models.estimators`) at the ground-truth centres jittered like
proposals, optionally more jitter on the poses (the official code's), optionally false
proposals away from everyone (which teach the confidence head to reject them), the L1 loss on
the offsets and a cross-entropy on the confidence.

The package's rooms: :mod:`~mvgnn.models.prg.network` (:class:`PRGNet`),
:mod:`~mvgnn.models.prg.graphs` (a frame's pose graphs and the training transform) and
:mod:`~mvgnn.models.prg.module` (:class:`PRGModule`).
"""

from mvgnn.models.prg import graphs, module, network
from mvgnn.models.prg.graphs import *  # noqa: F403
from mvgnn.models.prg.module import *  # noqa: F403
from mvgnn.models.prg.network import *  # noqa: F403

__all__ = [*graphs.__all__, *module.__all__, *network.__all__]
