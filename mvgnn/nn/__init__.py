"""Reusable graph layers (PyTorch Geometric); nothing here knows of poses or cameras."""

from mvgnn.nn.edge_conv_e import EdgeConvE
from mvgnn.nn.factorized import FirstLinear, is_monotone_after_first_linear, split_first_linear

__all__ = ["EdgeConvE", "FirstLinear", "is_monotone_after_first_linear", "split_first_linear"]
