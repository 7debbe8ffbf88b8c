"""The 2D backbone (PoseResNet), image decoding and backbone features as a FeatureSource."""

from __future__ import annotations

import ast
from pathlib import Path

import cv2
import numpy as np
import pytest
import torch
from torch import nn

from mvgnn.data.features import FeatureSource
from mvgnn.data.images import (
    IMAGENET_MEAN,
    IMAGENET_STD,
    BackboneFeatures,
    read_image,
    read_images,
)
from mvgnn.data.readers import ReaderError
from mvgnn.nn.backbone import PoseResNet

TINY = dict(widths=(4, 8, 8, 16), blocks=(1, 1, 1, 1), deconv_channels=8)


@pytest.fixture
def tiny():
    torch.manual_seed(0)
    return PoseResNet(16, **TINY)


# --- the network ----------------------------------------------------------------------------
@pytest.mark.parametrize("hw", [(64, 96), (70, 90), (33, 47)])
def test_backbone_output_has_stride_four(tiny, hw):
    h, w = hw
    out = tiny(torch.randn(2, 3, h, w))
    assert out.shape == (2, 16, -(-h // 4), -(-w // 4))
    assert tiny.stride == 4 and tiny.out_channels == 16


def test_backbone_depth_sets_the_head_and_stride():
    two_stages = PoseResNet(5, widths=(4, 8), blocks=(1, 2), deconv_channels=4)
    assert two_stages.encoder_stride == 8
    assert sum(isinstance(m, nn.ConvTranspose2d) for m in two_stages.modules()) == 1
    assert two_stages(torch.randn(1, 3, 20, 28)).shape == (1, 5, 5, 7)
    resnet18 = PoseResNet()
    assert sum(p.numel() for p in resnet18.stages.parameters()) == pytest.approx(11.17e6, rel=0.01)
    with pytest.raises(ValueError, match="equal length"):
        PoseResNet(widths=(4, 8), blocks=(1,))
    with pytest.raises(ValueError, match=r"expected \[V, 3, H, W\]"):
        two_stages(torch.randn(1, 1, 20, 28))


def test_backbone_forward_backward_reaches_every_parameter(tiny):
    images = torch.randn(3, 3, 40, 56)
    out = tiny(images)
    target = torch.rand_like(out)
    loss = ((out - target) ** 2).mean()
    loss.backward()
    for name, p in tiny.named_parameters():
        assert p.grad is not None and torch.isfinite(p.grad).all(), name
        assert p.grad.abs().sum() > 0, name
    # A few steps of Adam lower the loss: the network can fit a target.
    opt = torch.optim.Adam(tiny.parameters(), lr=1e-2)
    first = loss.item()
    for _ in range(20):
        opt.zero_grad()
        loss = ((tiny(images) - target) ** 2).mean()
        loss.backward()
        opt.step()
    assert loss.item() < 0.9 * first


def test_backbone_weights_round_trip_through_a_local_file(tiny, tmp_path):
    path = tmp_path / "weights.pt"
    torch.save(tiny.state_dict(), path)
    torch.manual_seed(1)
    other = PoseResNet(16, **TINY)
    images = torch.randn(1, 3, 32, 32)
    tiny.eval(), other.eval()
    assert not torch.allclose(tiny(images), other(images))
    assert other.load_weights(path) is other
    torch.testing.assert_close(other(images), tiny(images))
    # a checkpoint dict holding the state dict loads too
    torch.save({"state_dict": tiny.state_dict(), "epoch": 3}, tmp_path / "ckpt.pt")
    PoseResNet(16, **TINY).load_weights(tmp_path / "ckpt.pt")


def test_backbone_weight_errors_name_the_file(tiny, tmp_path):
    with pytest.raises(FileNotFoundError, match=r"absent\.pt"):
        tiny.load_weights(tmp_path / "absent.pt")
    corrupt = tmp_path / "corrupt.pt"
    corrupt.write_bytes(b"not a torch file at all")
    with pytest.raises(ValueError, match=r"corrupt\.pt: cannot be read"):
        tiny.load_weights(corrupt)
    wrong = tmp_path / "wrong.pt"
    torch.save(PoseResNet(3, **TINY).state_dict(), wrong)
    with pytest.raises(ValueError, match=r"wrong\.pt: does not fit PoseResNet"):
        tiny.load_weights(wrong)
    listed = tmp_path / "list.pt"
    torch.save([torch.zeros(1)], listed)
    with pytest.raises(ValueError, match=r"list\.pt: expected a state dict"):
        tiny.load_weights(listed)


def test_backbone_module_imports_nothing_else_of_mvgnn_nor_torchvision():
    import mvgnn.nn.backbone as module

    tree = ast.parse(Path(module.__file__).read_text())
    imported = [a.name for n in ast.walk(tree) if isinstance(n, ast.Import) for a in n.names]
    imported += [n.module for n in ast.walk(tree) if isinstance(n, ast.ImportFrom)]
    assert not [m for m in imported if m.split(".")[0] in ("mvgnn", "torchvision")], imported


# --- images ---------------------------------------------------------------------------------
def write_image(path, bgr):
    assert cv2.imwrite(str(path), bgr)
    return path


def test_read_image_is_rgb_normalised_and_resizes(tmp_path):
    bgr = np.zeros((6, 8, 3), dtype=np.uint8)
    bgr[..., 2] = 255  # red in OpenCV's BGR order
    bgr[0, 0] = (255, 0, 0)  # one blue pixel
    image = read_image(write_image(tmp_path / "red.png", bgr))
    assert image.shape == (3, 6, 8) and image.dtype == torch.float32
    mean, std = torch.tensor(IMAGENET_MEAN), torch.tensor(IMAGENET_STD)
    torch.testing.assert_close(image[:, 3, 3], (torch.tensor([1.0, 0.0, 0.0]) - mean) / std)
    torch.testing.assert_close(image[:, 0, 0], (torch.tensor([0.0, 0.0, 1.0]) - mean) / std)
    grey = read_image(write_image(tmp_path / "grey.png", np.full((5, 5), 128, np.uint8)))
    assert grey.shape == (3, 5, 5)
    assert read_image(tmp_path / "red.png", size=(16, 12)).shape == (3, 12, 16)
    stack = read_images([tmp_path / "red.png", tmp_path / "red.png"])
    assert stack.shape == (2, 3, 6, 8)


def test_read_image_errors_name_the_file(tmp_path):
    with pytest.raises(ReaderError, match=r"missing.jpg: cannot be read as an image \(no such"):
        read_image(tmp_path / "missing.jpg")
    corrupt = tmp_path / "corrupt.jpg"
    corrupt.write_bytes(b"\xff\xd8\xff garbage, not a JPEG")
    with pytest.raises(ReaderError, match=r"corrupt\.jpg: OpenCV cannot decode it"):
        read_image(corrupt)
    empty = tmp_path / "empty.png"
    empty.write_bytes(b"")
    with pytest.raises(ReaderError, match=r"empty\.png: empty file"):
        read_image(empty)
    small = write_image(tmp_path / "small.png", np.zeros((4, 4, 3), np.uint8))
    large = write_image(tmp_path / "large.png", np.zeros((8, 6, 3), np.uint8))
    with pytest.raises(ReaderError, match=r"large.png: image is 6 x 8 px, expected 4 x 4"):
        read_images([small, large])
    assert read_images([small, large], size=(4, 4)).shape == (2, 3, 4, 4)


# --- backbone features ----------------------------------------------------------------------
class ColumnIndex(nn.Module):
    """A fake stride-4 backbone whose map holds, in channel 0, its own column index and, in
    channel 1, its row index."""

    stride = 4

    def forward(self, images):
        v, _, h, w = images.shape
        hh, ww = -(-h // 4), -(-w // 4)
        cols = torch.arange(ww, dtype=images.dtype).expand(v, hh, ww)
        rows = torch.arange(hh, dtype=images.dtype)[:, None].expand(v, hh, ww)
        return torch.stack([cols, rows], dim=1)


@pytest.mark.parametrize("camera_size", [(200, 100), (100, 50), (210, 98)])
def test_backbone_features_read_the_cell_of_each_camera_pixel(camera_size):
    # Images resized from the camera's size to 100 x 50 (cv2.resize alignment:
    # u_in + 0.5 = (u + 0.5) 100 / W_cam); the maps are 25 x 13 cells.
    images = torch.zeros(2, 3, 50, 100)
    features = BackboneFeatures(ColumnIndex(), images, camera_size)
    assert isinstance(features, FeatureSource) and features.num_channels == 2
    w_cam, h_cam = camera_size
    g = torch.Generator().manual_seed(0)
    u = 6 + torch.rand(2, 200, generator=g) * (w_cam * 0.9 - 6)
    v = 6 + torch.rand(2, 200, generator=g) * (h_cam * 0.9 - 6)
    got = features.sample(torch.stack([u, v], dim=-1))
    u_in, v_in = (u + 0.5) * 100 / w_cam - 0.5, (v + 0.5) * 50 / h_cam - 0.5
    # cell j stands for input pixel 4 j + 1.5
    torch.testing.assert_close(got[..., 0], (u_in - 1.5) / 4, atol=1e-4, rtol=0)
    torch.testing.assert_close(got[..., 1], (v_in - 1.5) / 4, atol=1e-4, rtol=0)


def test_backbone_features_of_the_real_network_keep_gradients(tiny):
    images = torch.randn(2, 3, 48, 64, requires_grad=True)
    features = BackboneFeatures(tiny, images, (128, 96))
    out = features.sample(torch.tensor([[[10.0, 20.0]], [[100.0, 50.0]]]))
    assert out.shape == (2, 1, 16) and features.stride == 4
    out.sum().backward()
    assert images.grad is not None and images.grad.abs().sum() > 0
