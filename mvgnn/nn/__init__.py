"""Reusable graph layers (PyTorch Geometric); nothing here knows of poses or cameras."""

from mvgnn.nn.dense import DenseEdgeConvE
from mvgnn.nn.edge_conv_e import EdgeConvE
from mvgnn.nn.factorized import FactorizedEdgeConvE, LinearStack

__all__ = ["DenseEdgeConvE", "EdgeConvE", "FactorizedEdgeConvE", "LinearStack"]
