"""Reusable graph layers (PyTorch Geometric); nothing here knows of poses or cameras."""

from mvgnn.nn.edge_conv_e import EdgeConvE
from mvgnn.nn.factorized import FirstLinear, split_first_linear

__all__ = ["EdgeConvE", "FirstLinear", "split_first_linear"]
