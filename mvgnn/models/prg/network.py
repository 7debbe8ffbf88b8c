"""PRG's network: :class:`PRGNet` (cross-view EdgeConv-E layers over each person's
joints-by-views graph, a max-pool over the views, skeleton EdgeConv-E layers over the
joints, the offset and confidence heads). The package docstring (:mod:`mvgnn.models.prg`)
describes its inputs."""

from __future__ import annotations

import torch
from torch import Tensor, nn
from torch_geometric.utils import scatter

from mvgnn.nn import FactorizedEdgeConvE

__all__ = ["PRGNet"]


class PRGNet(nn.Module):
    r"""The PRG network: per-joint 3D offsets and confidences of initial poses.

    .. math::
        \mathbf{h}^0 = \Vert_k \mathrm{ReLU}(W_k \mathbf{u}_k), \quad
        \mathbf{h}^{l+1} = S_l \mathbf{h}^l + \mathrm{EdgeConvE}_l(\mathbf{h}^l, \mathbf{e}),
        \quad \mathbf{g}_j = \max_{v\ \mathrm{sees}\ j} \mathbf{h}^2_{j,v}, \quad
        \mathbf{g}^{l+1} = S_l \mathbf{g}^l + \mathrm{EdgeConvE}_l(\mathbf{g}^l)

    then ``offset_j = MLP_o(g_j)`` and ``logit_j = MLP_c(g_j)``; ``u_k`` are the node inputs
    (visual, joint type, xyz and, if enabled, prior and camera). With ``initial_confidence``
    a third MLP gives ``MLP_i(g_j)``, the logit of how good the joint already was before the
    offset: where it says the start was better than the refinement, the module keeps it, so
    that refining never has to hurt a good input.

    Args:
        visual_channels: width of the visual input (``16 K`` for ``K`` descriptor offsets).
        num_joints: ``J`` (the one-hot joint type).
        hidden_channels: width of the EdgeConv-E layers.
        visual_embed, joint_embed, coord_embed: the input FC widths.
        prior_embed: width of the prior FC (confidence, missing); 0 disables the input.
        camera_embed: width of the camera FC (image axes, mm per px); 0 disables it.
        cross_layers: EdgeConv-E layers over the joints-by-views graph (the paper: 2).
        skeleton_layers: EdgeConv-E layers over the pooled skeleton (the paper: 3).
        head_hidden: hidden width of the two-layer offset and confidence MLPs.
        initial_confidence: also predict the initial joint's confidence (not in the paper).
    """

    def __init__(
        self,
        visual_channels: int,
        num_joints: int = 15,
        hidden_channels: int = 64,
        visual_embed: int = 64,
        joint_embed: int = 16,
        coord_embed: int = 16,
        prior_embed: int = 8,
        camera_embed: int = 16,
        cross_layers: int = 2,
        skeleton_layers: int = 3,
        head_hidden: int = 64,
        initial_confidence: bool = False,
    ):
        super().__init__()

        def fc(n_in: int, n_out: int) -> nn.Module:
            return nn.Sequential(nn.Linear(n_in, n_out), nn.ReLU())

        self.num_joints = num_joints
        self.visual = fc(visual_channels, visual_embed)
        self.joint = fc(num_joints, joint_embed)
        self.coords = fc(3, coord_embed)
        self.prior = fc(2, prior_embed) if prior_embed > 0 else None
        self.camera = fc(7, camera_embed) if camera_embed > 0 else None
        width = visual_embed + joint_embed + coord_embed + prior_embed + camera_embed
        self.cross, self.cross_skips = self._stack(width, hidden_channels, cross_layers, 2)
        width = hidden_channels if cross_layers else width
        self.skeleton, self.skeleton_skips = self._stack(width, hidden_channels, skeleton_layers, 0)
        width = hidden_channels if skeleton_layers else width
        self.offset_head = nn.Sequential(
            nn.Linear(width, head_hidden), nn.ReLU(), nn.Linear(head_hidden, 3)
        )
        self.confidence_head = nn.Sequential(
            nn.Linear(width, head_hidden), nn.ReLU(), nn.Linear(head_hidden, 1)
        )
        self.initial_head = None
        if initial_confidence:
            self.initial_head = nn.Sequential(
                nn.Linear(width, head_hidden), nn.ReLU(), nn.Linear(head_hidden, 1)
            )
        # Start from "keep the initial pose": the refinement is learned as a correction.
        nn.init.zeros_(self.offset_head[-1].weight)
        nn.init.zeros_(self.offset_head[-1].bias)

    @staticmethod
    def _stack(width: int, hidden: int, layers: int, edge_dim: int):
        convs, skips = nn.ModuleList(), nn.ModuleList()
        for _ in range(layers):
            convs.append(FactorizedEdgeConvE(width, hidden, edge_dim=edge_dim, act_last=True))
            skips.append(nn.Identity() if width == hidden else nn.Linear(width, hidden))
            width = hidden
        return convs, skips

    def embed(self, x, joint_type, xyz, prior=None, camera=None) -> Tensor:
        """The first node features ``[N, H0]`` from the node inputs (``[N, *]`` each)."""
        onehot = nn.functional.one_hot(joint_type, self.num_joints).to(x.dtype)
        parts = [self.visual(x), self.joint(onehot), self.coords(xyz)]
        if self.prior is not None:
            parts.append(self.prior(prior))
        if self.camera is not None:
            parts.append(self.camera(camera))
        return torch.cat(parts, dim=-1)

    def forward(
        self,
        x: Tensor,
        joint_type: Tensor,
        xyz: Tensor,
        mask: Tensor,
        edge_index: Tensor,
        edge_attr: Tensor,
        pool_index: Tensor,
        skeleton_edge_index: Tensor,
        num_pooled: int,
        prior: Tensor | None = None,
        camera: Tensor | None = None,
    ) -> tuple[Tensor, Tensor]:
        """Offsets ``[num_pooled, 3]`` (in units of the module's offset scale) and confidence
        logits ``[num_pooled]`` of the joints of a batch of pose graphs; with
        ``initial_confidence`` the logits are ``[num_pooled, 2]``: the refined joint's and the
        initial joint's.

        Args:
            x ``[N, F]``, joint_type ``[N]`` long, xyz ``[N, 3]``, mask ``[N]`` bool (the view
            sees the joint; edges out of unseen nodes are dropped here), edge_index ``[2, E]``
            with edge_attr ``[E, 2]``, pool_index ``[N]`` (node -> joint), the pooled graph's
            skeleton_edge_index ``[2, E']``, num_pooled (``P J``), prior ``[N, 2]`` and
            camera ``[N, 7]`` where the network takes them.
        """
        keep = mask[edge_index[0]]
        edge_index, edge_attr = edge_index[:, keep], edge_attr[keep]
        h = self.embed(x, joint_type, xyz, prior, camera)
        for conv, skip in zip(self.cross, self.cross_skips, strict=True):
            h = skip(h) + conv(h, edge_index, edge_attr)
        # A joint no view sees pools to zeros (scatter's empty max) and is refined from its
        # neighbours along the skeleton only.
        g = scatter(h[mask], pool_index[mask], dim=0, dim_size=num_pooled, reduce="max")
        for conv, skip in zip(self.skeleton, self.skeleton_skips, strict=True):
            g = skip(g) + conv(g, skeleton_edge_index)
        logits = self.confidence_head(g)
        if self.initial_head is not None:
            logits = torch.cat([logits, self.initial_head(g)], dim=-1)
        return self.offset_head(g), logits.squeeze(-1)
