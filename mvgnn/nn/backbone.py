"""A small 2D backbone for users who have images: ResNet encoder + deconvolution head.

The Simple Baselines design (Xiao et al., ECCV 2018) that VoxelPose uses as its 2D network:
a ResNet (7x7 stride-2 stem, max-pool, stages of basic residual blocks, each after the first
halving the resolution) followed by stride-2 4x4 transposed convolutions back up to stride
4 and a 1x1 convolution to the output channels. Plain torch (no torchvision); weights are
only ever loaded from a local file (:meth:`PoseResNet.load_weights`), never downloaded.

The features are read at pixels by ``mvgnn.data.images.BackboneFeatures`` (a
``FeatureSource``); this module knows nothing of cameras or poses.
"""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence
from pathlib import Path

import torch
import torch.nn.functional as F
from torch import Tensor, nn

__all__ = ["BasicBlock", "PoseResNet"]


class BasicBlock(nn.Module):
    """Two 3x3 convolutions with batch norm and a residual shortcut (1x1 when the shape
    changes): ``[B, C_in, H, W] -> [B, C_out, H / stride, W / stride]``."""

    def __init__(self, in_channels: int, out_channels: int, stride: int = 1):
        super().__init__()
        self.conv1 = nn.Conv2d(in_channels, out_channels, 3, stride, 1, bias=False)
        self.bn1 = nn.BatchNorm2d(out_channels)
        self.conv2 = nn.Conv2d(out_channels, out_channels, 3, 1, 1, bias=False)
        self.bn2 = nn.BatchNorm2d(out_channels)
        self.shortcut = (
            nn.Identity()
            if stride == 1 and in_channels == out_channels
            else nn.Sequential(
                nn.Conv2d(in_channels, out_channels, 1, stride, bias=False),
                nn.BatchNorm2d(out_channels),
            )
        )

    def forward(self, x: Tensor) -> Tensor:
        y = F.relu(self.bn1(self.conv1(x)))
        y = self.bn2(self.conv2(y))
        return F.relu(y + self.shortcut(x))


class PoseResNet(nn.Module):
    """Images ``[V, 3, H, W]`` -> feature maps ``[V, C, ceil(H / 4), ceil(W / 4)]``.

    Args:
        out_channels: ``C`` (16 = the 15 canonical joints + the centre, like the heatmaps).
        widths: channels of the ResNet stages (ResNet-18: 64, 128, 256, 512).
        blocks: basic blocks per stage (ResNet-18: 2, 2, 2, 2).
        deconv_channels: channels of the transposed convolutions (Simple Baselines: 256).
        in_channels: image channels.

    The encoder's stride is ``4 * 2 ** (len(widths) - 1)`` (32 for four stages); the head
    has ``len(widths) - 1`` transposed convolutions, so the output stride is always
    :attr:`stride` = 4. An image whose sides are not multiples of the encoder stride is
    zero-padded on the right and bottom (zero = the mean colour after normalisation) and
    the output cropped to ``ceil(H / 4) x ceil(W / 4)``. Output cell ``(i, j)`` stands for
    input pixel ``(x, y) = (4 j + 1.5, 4 i + 1.5)``: the convention of
    ``mvgnn.data.features.FeatureMaps`` and of the stride-4 targets of
    ``mvgnn.data.heatmaps.render_heatmaps``, which a trained network learns to follow.
    """

    stride = 4

    def __init__(
        self,
        out_channels: int = 16,
        *,
        widths: Sequence[int] = (64, 128, 256, 512),
        blocks: Sequence[int] = (2, 2, 2, 2),
        deconv_channels: int = 256,
        in_channels: int = 3,
    ):
        super().__init__()
        widths, blocks = [int(w) for w in widths], [int(b) for b in blocks]
        if not widths or len(widths) != len(blocks) or min(widths + blocks) < 1:
            raise ValueError(
                f"PoseResNet: widths {widths} and blocks {blocks} must be non-empty, of equal "
                "length and positive"
            )
        self.config = {
            "out_channels": int(out_channels),
            "widths": tuple(widths),
            "blocks": tuple(blocks),
            "deconv_channels": int(deconv_channels),
            "in_channels": int(in_channels),
        }
        self.stem = nn.Sequential(
            nn.Conv2d(in_channels, widths[0], 7, 2, 3, bias=False),
            nn.BatchNorm2d(widths[0]),
            nn.ReLU(inplace=True),
            nn.MaxPool2d(3, 2, 1),
        )
        stages, previous = [], widths[0]
        for i, (width, count) in enumerate(zip(widths, blocks, strict=True)):
            layers = [BasicBlock(previous, width, 1 if i == 0 else 2)]
            layers += [BasicBlock(width, width) for _ in range(count - 1)]
            stages.append(nn.Sequential(*layers))
            previous = width
        self.stages = nn.Sequential(*stages)
        head = []
        for _ in range(len(widths) - 1):
            head += [
                nn.ConvTranspose2d(previous, deconv_channels, 4, 2, 1, bias=False),
                nn.BatchNorm2d(deconv_channels),
                nn.ReLU(inplace=True),
            ]
            previous = deconv_channels
        self.head = nn.Sequential(*head)
        self.final = nn.Conv2d(previous, out_channels, 1)
        self.encoder_stride = 4 * 2 ** (len(widths) - 1)
        self.reset_parameters()

    @property
    def out_channels(self) -> int:
        return self.final.out_channels

    def reset_parameters(self) -> None:
        """He-normal convolutions, unit batch norms, a small normal final layer (as Simple
        Baselines initialises its head)."""
        for m in self.modules():
            if isinstance(m, nn.Conv2d | nn.ConvTranspose2d):
                nn.init.kaiming_normal_(m.weight, mode="fan_out", nonlinearity="relu")
            elif isinstance(m, nn.BatchNorm2d):
                nn.init.ones_(m.weight)
                nn.init.zeros_(m.bias)
        nn.init.normal_(self.final.weight, std=0.001)
        nn.init.zeros_(self.final.bias)

    def forward(self, images: Tensor) -> Tensor:
        """``[V, 3, H, W]`` (normalised images) -> ``[V, C, ceil(H / 4), ceil(W / 4)]``."""
        if images.dim() != 4 or images.shape[1] != self.config["in_channels"]:
            raise ValueError(
                f"PoseResNet: images have shape {tuple(images.shape)}, expected "
                f"[V, {self.config['in_channels']}, H, W]"
            )
        h, w = images.shape[-2:]
        s = self.encoder_stride
        x = F.pad(images, (0, -w % s, 0, -h % s))
        x = self.final(self.head(self.stages(self.stem(x))))
        return x[..., : -(-h // self.stride), : -(-w // self.stride)]

    def load_weights(self, path: str | os.PathLike, *, strict: bool = True) -> PoseResNet:
        """Load a state dict saved with ``torch.save(model.state_dict(), path)`` (or a
        checkpoint dict holding one under ``"state_dict"``) from a local file; returns self.

        Loading uses ``weights_only=True`` (tensors and plain containers only). Raises
        ``FileNotFoundError`` for a missing file and ``ValueError`` naming the file for one
        that is not a state dict of this architecture.
        """
        path = Path(path)
        if not path.is_file():
            raise FileNotFoundError(f"{path}: no such weights file")
        try:
            state = torch.load(path, map_location="cpu", weights_only=True)
        except Exception as err:  # torch raises several types for a corrupt file
            raise ValueError(f"{path}: cannot be read as torch weights ({err})") from None
        if isinstance(state, Mapping) and "state_dict" in state:
            state = state["state_dict"]
        if not isinstance(state, Mapping) or not all(isinstance(v, Tensor) for v in state.values()):
            raise ValueError(f"{path}: expected a state dict {{name: tensor}}")
        try:
            self.load_state_dict(state, strict=strict)
        except RuntimeError as err:
            raise ValueError(
                f"{path}: does not fit PoseResNet{self.config}: {err}".replace("\n", " ")
            ) from None
        return self

    def extra_repr(self) -> str:
        c = self.config
        return f"out_channels={c['out_channels']}, widths={c['widths']}, blocks={c['blocks']}"
