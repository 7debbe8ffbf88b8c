"""Is a rig at human scale, in millimetres, and usable? Checked before a run, not after.

Nothing here reads a file or runs a model: the checks look at the cameras (and the capture
box where there is one) and say what is wrong in one line naming the camera or the key and
the number. Where the geometry says something is surely wrong but the run can go on, a
:class:`RigWarning`; where it cannot give anything but nonsense, a :class:`RigScaleError`.

Human scale, the yardstick of every rule (all in mm after the units are settled):

* people are 1-2 m tall; a capture space for them spans 2-50 m; so do rigs (Shelf 7.4 m,
  Campus 19.5 m, Panoptic's five HD cameras 4.8 m between the farthest two).

The rules:

* **units** (:func:`rig_units`): a rig whose cameras (more than half of them) lie within
  :data:`METRES_SPAN` = 100 units of one camera is in metres: in millimetres they would all
  be within 10 cm of each other, closer than any multi-view rig for people, while a rig in
  metres spans 2-50 units. The margin is 20x on the millimetre side (2 m, the smallest rig,
  is 2000 units) and 2x on the metre side. Such a rig is **converted** to millimetres
  (``t`` x 1000; ``K``, ``R`` and the distortion have no units) with a warning saying so:
  a user's calibration in metres is the common case, the verdict is unambiguous at these
  margins, and a rig already in millimetres (e.g. a 4D-Association file, which its reader
  converts) never converts again, since the rule reads the numbers, not the format.
* **capture box** (:func:`check_space`): a given box less than :data:`MIN_SPACE_MM` = 1 m
  across in every direction cannot hold a standing person: refused, naming the key (in
  metres? the message gives the mm values), unless the rig is in metres too and the box at
  most :data:`METRES_SPAN` units across, when it is converted with the rig (a warning says
  so). A box derived from the cameras whose floor is less than 1 m across is refused too
  (a rig in cm, or seeing almost no floor). A box more than :data:`MAX_SPACE_MM` = 100 m
  across (2x the largest capture space for people) is refused too: the chain reads
  positions relative to the box, and its modules were trained in 7-13 m boxes.
* **cameras** (:func:`camera_warnings`): two cameras with the same ``K``, ``R`` and ``t``
  (a copied calibration); a camera more than :data:`FAR_CAMERA_MM` = 50 m from its nearest
  neighbour and 5x farther than the rig's typical neighbour distance (a typo in ``t``);
  absurd distortion (:func:`distortion_problems`: ``|k1| > 1``, tangential terms beyond
  0.1, a radial model that folds back inside the image, or one that moves the image corner
  by more than 3x); a camera that sees no part of the capture box.
* **memory** (:func:`check_budget`): a size that would need more than
  :data:`MEMORY_BUDGET_BYTES` (4 GiB) is refused with the number, before anything is
  allocated.

:func:`check_rig` runs them all in the order a run needs them (units, then the box, then the
cameras against the box) and returns the rig in millimetres with the warnings' texts.

The package's modules: :mod:`~mvgnn.geometry.sanity.limits` (the rules' numbers, the
warning and errors, the memory budget), :mod:`~mvgnn.geometry.sanity.scale` (units, the
capture box), :mod:`~mvgnn.geometry.sanity.cameras` (the cameras) and
:mod:`~mvgnn.geometry.sanity.rig` (:func:`check_rig`).
"""

from mvgnn.geometry.sanity import cameras, limits, rig, scale
from mvgnn.geometry.sanity.cameras import *  # noqa: F403
from mvgnn.geometry.sanity.limits import *  # noqa: F403
from mvgnn.geometry.sanity.rig import *  # noqa: F403
from mvgnn.geometry.sanity.scale import *  # noqa: F403

__all__ = [*cameras.__all__, *limits.__all__, *rig.__all__, *scale.__all__]
