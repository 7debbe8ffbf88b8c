"""CMU motion capture (mocap.cs.cmu.edu) in Acclaim ASF (skeleton) / AMC (motion) form.

ASF: ``:units`` (``length`` 0.45 in CMU files: a file length unit is ``1 / length`` inch, so
mm = value / length * 25.4), ``:root`` (``order`` of the AMC root channels, ``axis`` order,
``position``, ``orientation``), ``:bonedata`` (per bone: ``direction`` - unit vector in world
axes at the rest pose - ``length``, ``axis`` - three angles and their order, giving the bone's
local frame ``C`` - ``dof`` and ``limits``) and ``:hierarchy`` (parent -> children).
AMC: a header, then per frame its number and one line per bone with degrees of freedom, the
values in the bone's ``dof`` order (the root's in its ``order``), at 120 fps for CMU.

Forward kinematics (Acclaim convention, column vectors): a bone's local rotation is
``L = C M C^T`` with ``M`` its ``dof`` rotations composed in their listed order (``rx ry rz``
-> ``Rz Ry Rx``) and ``C`` likewise from ``axis``; its global rotation ``G = G_parent L``;
its end ``p = p_parent + length * G direction``. The root sits at ``position + (TX, TY,
TZ)``. Positions come out in the data's world axes: **y up**, the ground near ``y = 0``;
:data:`Y_UP_TO_Z_UP` / :meth:`MotionClip.z_up` turn them into a z-up world.

The package's modules: :mod:`~mvgnn.data.readers.cmu_mocap.skeleton` (the records, the
constants and forward kinematics), :mod:`~mvgnn.data.readers.cmu_mocap.asf` (:func:`read_asf`)
and :mod:`~mvgnn.data.readers.cmu_mocap.amc` (:func:`read_amc`).
"""

from mvgnn.data.readers.cmu_mocap.amc import read_amc
from mvgnn.data.readers.cmu_mocap.asf import read_asf
from mvgnn.data.readers.cmu_mocap.skeleton import (
    CMU_FPS,
    INCH_MM,
    ROOT,
    Y_UP_TO_Z_UP,
    AsfBone,
    AsfSkeleton,
    MotionClip,
)

__all__ = [
    "CMU_FPS",
    "INCH_MM",
    "ROOT",
    "Y_UP_TO_Z_UP",
    "AsfBone",
    "AsfSkeleton",
    "MotionClip",
    "read_amc",
    "read_asf",
]
