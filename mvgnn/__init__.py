"""mvgnn: graph-based multi-view multi-person 3D human pose estimation.

Implements Wu et al., "Graph-Based 3D Multi-Person Pose Estimation Using Multi-View Images"
(ICCV 2021) on PyTorch Geometric. Sub-packages import lazily: ``import mvgnn`` is cheap.
"""

__version__ = "0.1.0"
