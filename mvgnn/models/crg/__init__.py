"""CRG, the centre refinement graph (paper section 3.3 and appendix figure (b)), in four rooms:

* :mod:`~mvgnn.models.crg.network`: :class:`CRGNet`, the network (a complete graph over the
  views of each 3D query; residual EdgeConv layers, a max-pool over the views, one FC);
* :mod:`~mvgnn.models.crg.queries`: the training queries of a frame and their Gaussian target;
* :mod:`~mvgnn.models.crg.inputs`: what each view says about a query (the node inputs), as a
  PyG batch or as dense tensors;
* :mod:`~mvgnn.models.crg.module`: :class:`CRGModule`, the Lightning system (loss, metrics,
  optimiser, and the search of :mod:`mvgnn.models.search` with the network as its scorer),
  and :class:`CentreScorerModule`, what it shares with the MLP-Baseline.
"""

from mvgnn.models.crg.inputs import candidate_rays, query_batch, query_tensors
from mvgnn.models.crg.module import CentreScorerModule, CRGModule
from mvgnn.models.crg.network import CRGNet
from mvgnn.models.crg.queries import TrainingQueries, centre_target, sample_training_queries

__all__ = [
    "CRGModule",
    "CRGNet",
    "CentreScorerModule",
    "TrainingQueries",
    "candidate_rays",
    "centre_target",
    "query_batch",
    "query_tensors",
    "sample_training_queries",
]
