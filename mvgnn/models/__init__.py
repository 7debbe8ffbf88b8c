"""The graph modules, each a plain ``nn.Module`` network plus its ``LightningModule``:

* :mod:`mvgnn.models.mmg` — MMG (``MMGNet``, ``MMGModule``; the Epi and GT matchers too);
* :mod:`mvgnn.models.crg` — CRG (``CRGNet``, ``CRGModule``) and the search it runs
  (:mod:`mvgnn.models.search`);
* :mod:`mvgnn.models.mlp_baseline` — the paper's MLP-Baseline for CRG (its network: CRG's
  system with ``net: MLPBaselineNet``);
* :mod:`mvgnn.models.nets` — how a system takes its network from a ``net:`` config;
* :mod:`mvgnn.models.association` — clustering matched candidates and triangulating them.

Import the submodule you need (``import lightning`` takes seconds, so nothing is imported
here).
"""
