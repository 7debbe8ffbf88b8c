# CRG's scorer (paper appendix figure (b)): residual EdgeConv layers over each query's
# complete graph of views, a max-pool over the views, one FC.
_target_: mvgnn.models.crg.CRGNet
hidden_channels: 48          # EdgeConv width
visual_embed: 32             # FC widths of the three vertex inputs
coord_embed: 8
score_embed: 8
num_layers: 3                # residual EdgeConv layers (the paper: 3)
edge_hidden: []              # hidden widths of each EdgeConv's h_theta ([]: one layer)
head_hidden: 0               # 0: the paper's single FC after the view max-pool
view_mean_embed: 0           # > 0: embed the views' mean descriptor into every node (0: the paper)
