"""Images for the backbone route: decoding with OpenCV, and a backbone's feature maps as a
:class:`~mvgnn.data.features.FeatureSource`.

:func:`read_image` / :func:`read_images` decode files with OpenCV (BGR -> RGB), optionally
resize them, and normalise with the ImageNet mean and standard deviation (what ResNet
backbones are trained with). :class:`BackboneFeatures` runs any ``nn.Module`` that maps
``[V, 3, H, W]`` to stride-``s`` maps ``[V, C, h, w]`` (e.g. :class:`mvgnn.nn.backbone.
PoseResNet`) and samples the result at camera pixels, whatever resize came before.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from pathlib import Path

import cv2
import numpy as np
import torch
from torch import Tensor, nn

from mvgnn.data.features import FeatureMaps
from mvgnn.data.readers.errors import ReaderError

__all__ = [
    "IMAGENET_MEAN",
    "IMAGENET_STD",
    "BackboneFeatures",
    "read_image",
    "read_images",
]

#: RGB channel statistics of ImageNet (0..1 intensities).
IMAGENET_MEAN = (0.485, 0.456, 0.406)
IMAGENET_STD = (0.229, 0.224, 0.225)


def read_image(
    path: str | os.PathLike,
    *,
    size: tuple[int, int] | None = None,
    mean: Sequence[float] = IMAGENET_MEAN,
    std: Sequence[float] = IMAGENET_STD,
    dtype: torch.dtype = torch.float32,
) -> Tensor:
    """An image file as a normalised RGB tensor ``[3, H, W]``.

    Args:
        path: any format OpenCV decodes (JPEG, PNG, ...); grey images become 3 channels.
        size: ``(width, height)`` px to resize to (bilinear, pixel centres aligned as
            ``cv2.resize`` does), or ``None`` to keep the file's size.
        mean, std: per-channel (R, G, B) statistics of 0..1 intensities.

    Raises :class:`~mvgnn.data.readers.ReaderError` naming the file when it is missing,
    empty or cannot be decoded.
    """
    path = Path(path)
    try:
        # imdecode over a byte buffer rather than imread: imread returns None without a
        # reason, and fails on non-ASCII paths on some platforms.
        data = np.fromfile(path, dtype=np.uint8)
    except OSError as err:
        reason = "no such file" if not path.exists() else err.strerror or str(err)
        raise ReaderError(f"{path}: cannot be read as an image ({reason})") from None
    if data.size == 0:
        raise ReaderError(f"{path}: empty file, expected an image")
    try:
        bgr = cv2.imdecode(data, cv2.IMREAD_COLOR)
    except cv2.error:
        bgr = None
    if bgr is None:
        raise ReaderError(
            f"{path}: OpenCV cannot decode it as an image (corrupt or unknown format)"
        )
    if size is not None:
        width, height = (int(v) for v in size)
        if width < 1 or height < 1:
            raise ValueError(f"read_image: size {size} must be positive (width, height)")
        if (bgr.shape[1], bgr.shape[0]) != (width, height):
            bgr = cv2.resize(bgr, (width, height), interpolation=cv2.INTER_LINEAR)
    rgb = cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB)
    # IMREAD_COLOR always yields 8-bit BGR.
    image = torch.from_numpy(rgb.astype(np.float32) / 255.0).permute(2, 0, 1)
    mean_t = torch.as_tensor(mean, dtype=torch.float32).view(3, 1, 1)
    std_t = torch.as_tensor(std, dtype=torch.float32).view(3, 1, 1)
    return ((image - mean_t) / std_t).to(dtype).contiguous()


def read_images(
    paths: Sequence[str | os.PathLike], *, size: tuple[int, int] | None = None, **kwargs
) -> Tensor:
    """One image per view ``[V, 3, H, W]`` (see :func:`read_image`); without ``size`` every
    file must have the size of the first (a ReaderError names the one that differs)."""
    images = [read_image(p, size=size, **kwargs) for p in paths]
    if not images:
        raise ValueError("read_images: no paths given")
    first = tuple(images[0].shape[1:])
    for path, image in zip(paths, images, strict=True):
        if tuple(image.shape[1:]) != first:
            raise ReaderError(
                f"{path}: image is {image.shape[2]} x {image.shape[1]} px, expected "
                f"{first[1]} x {first[0]} like {paths[0]} (pass size= to resize)"
            )
    return torch.stack(images)


class BackboneFeatures:
    """A backbone's feature maps of one multi-view frame, sampled at camera pixels.

    Args:
        backbone: ``[V, 3, H, W] -> [V, C, h, w]``, stride ``backbone.stride`` (inferred as
            ``round(H / h)`` if it has none).
        images: ``[V, 3, H, W]`` network input (e.g. :func:`read_images`), possibly resized
            from the camera images.
        image_size: ``[V, 2]`` or ``[2]``: (width, height) px of the camera images the
            ``images`` show (the cameras' ``image_size``).

    The backbone runs once, here, under the caller's grad mode (so a training loop can
    back-propagate through :meth:`sample`). Map cell ``j`` stands for input pixel
    ``s j + (s - 1) / 2``; with the resize ``u_in + 0.5 = (u + 0.5) W / W_cam`` the maps cover
    ``s w W_cam / W`` camera px, which is the extent handed to
    :class:`~mvgnn.data.features.FeatureMaps` (so padding a network adds beyond the image
    costs no misalignment).
    """

    def __init__(self, backbone: nn.Module, images: Tensor, image_size: Tensor | Sequence):
        if images.dim() != 4:
            raise ValueError(
                f"BackboneFeatures: images have shape {tuple(images.shape)}, expected [V, 3, H, W]"
            )
        maps = backbone(images)
        if maps.dim() != 4 or maps.shape[0] != images.shape[0]:
            raise ValueError(
                f"BackboneFeatures: the backbone gave {tuple(maps.shape)}, expected "
                f"[{images.shape[0]}, C, h, w]"
            )
        height, width = images.shape[-2:]
        stride = getattr(backbone, "stride", None)
        if stride is None:
            stride = round(height / maps.shape[-2])
        camera = torch.as_tensor(image_size, dtype=maps.dtype, device=maps.device)
        camera = camera.expand(images.shape[0], 2)
        covered_input = maps.new_tensor(
            [float(stride * maps.shape[-1]), float(stride * maps.shape[-2])]
        )
        covered = covered_input * camera / maps.new_tensor([float(width), float(height)])
        self.stride = int(stride)
        self.maps = FeatureMaps(maps, covered)

    @property
    def num_channels(self) -> int:
        return self.maps.num_channels

    def sample(self, pixels: Tensor) -> Tensor:
        """Features at camera pixels ``[V, N, 2]`` -> ``[V, N, C]`` (bilinear, zero outside)."""
        return self.maps.sample(pixels)
