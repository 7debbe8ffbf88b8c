# The MLP-Baseline's scorer: CRG's per-view inputs concatenated over a fixed view order into
# an MLP of about CRG's parameter count.
_target_: mvgnn.models.mlp_baseline.MLPBaselineNet
num_views: 5                 # the rig's view count (fixed: the MLP cannot take another)
hidden_channels: null        # null: match the parameter count of CRG built from `crg`
num_layers: 2
crg: null                    # CRGNet widths to match (null: its defaults, as in crg.yaml)
