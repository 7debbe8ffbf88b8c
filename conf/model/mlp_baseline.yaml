# The MLP-Baseline of the CRG ablation (paper table 4): CRG's system (inputs, training queries,
# target, loss, search) with another net: CRG's per-view inputs concatenated over a fixed view
# order into an MLP of about CRG's parameter count (conf/model/net/mlp_baseline.yaml).
defaults:
  - crg
  - override net: mlp_baseline
  - _self_
