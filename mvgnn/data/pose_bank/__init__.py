"""The pose bank: real 3D human poses for synthetic scenes, in ``canonical15``.

Image-free training (VoxelPose's recipe) places real 3D poses in a rig's space and renders
their 2D evidence. The poses come from the CMU Graphics Lab Motion Capture Database (ASF/AMC,
:func:`~mvgnn.data.readers.read_amc`) and optionally from Panoptic ground truth; the bank
shipped with the package (``mvgnn/assets/pose_bank.npz``, see ``mvgnn/assets/README.md``)
holds **CMU poses only** (Panoptic's terms are research-only, and its 20 frames are our
Panoptic evaluation poses).

Conventions of every pose in a bank (millimetres, world z up):

* joints: ``canonical15`` (:mod:`mvgnn.skeletons`), root = ``hip_centre`` (index 2);
* the root at ``x = y = 0``, its height kept;
* the floor at ``z = 0``, **per pose**: each pose is lowered or raised so that its lower
  ankle joint lies at ``z = 0``. Per pose rather than per clip because the bank stores
  poses, not trajectories, and the scene sampler puts each one on the scene's floor on its
  own: a per-clip floor would carry the clip's terrain into the scene (CMU 03_01/03_02 walk
  over raised terrain: their lower ankle climbs up to 370 / 270 mm above the clip's lowest,
  so a per-clip floor would float those poses up to ~0.4 m above a flat floor). The
  price: the flight phase of a jump is set down on the floor. ``z = 0`` is the ankle-joint
  plane; the real sole lies ~80 mm lower (CMU 02's stance ankles: 77-83 mm above the mocap
  floor), and joints other than the ankles may go slightly below it (a hand on the floor);
* the orientation is kept (the sampler rotates about the vertical through the root).

Near-duplicates (consecutive 120 fps frames, repeated walk cycles) are dropped greedily in a
fixed order (sources sorted, then frames): a pose is dropped when its root-aligned MPJPE
(3D root alignment, mean over the 15 joints) to a pose already kept is at most
:data:`DEDUP_MM`. Each pose keeps its provenance (``"cmu:02_01:frame 120"``: AMC frame
number; ``"panoptic:160906_band1:frame 168:body 0"``).

``experiments/build_pose_bank.py`` rebuilds the shipped file from the raw clips
(deterministically; :func:`save_pose_bank` writes fixed zip timestamps) and prints its
statistics.

The package's modules: :mod:`~mvgnn.data.pose_bank.bank` (:class:`PoseBank`, the constants,
the measures), :mod:`~mvgnn.data.pose_bank.build` (building a bank from the raw sources) and
:mod:`~mvgnn.data.pose_bank.files` (saving and loading one).
"""

from mvgnn.data.pose_bank import bank, build, files
from mvgnn.data.pose_bank.bank import *  # noqa: F403
from mvgnn.data.pose_bank.build import *  # noqa: F403
from mvgnn.data.pose_bank.files import *  # noqa: F403

__all__ = [*bank.__all__, *build.__all__, *files.__all__]
