"""Splitting a network into its first linear layer and the rest.

EdgeConv-style layers feed ``h(concat(x_i, x_j - x_i, e))`` for every edge. When ``h`` starts
with a linear map ``W = [W_i | W_j | W_e]`` that first layer factorises exactly:

    W @ concat(x_i, x_j - x_i, e) + b = ((W_i - W_j) @ x_i + b) + W_j @ x_j + W_e @ e

so the node parts cost one matrix product per *node* instead of per *edge*, and each edge only
pays a gather and an add (plus ``W_e @ e``, cheap for the few edge features used here). This
module finds that first layer in the network kinds we know the forward pass of and returns the
rest of the network as a callable, so a layer can run ``tail(pre_activation)`` per edge.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import NamedTuple

import torch
import torch.nn.functional as F
from torch import Tensor
from torch.nn.parameter import UninitializedParameter
from torch_geometric.nn import MLP
from torch_geometric.nn import Linear as PygLinear

__all__ = ["FirstLinear", "is_monotone_after_first_linear", "split_first_linear"]

# Exact types only: a subclass may override ``forward`` and then the factorisation is wrong.
_LINEAR_TYPES = (torch.nn.Linear, PygLinear)
# Elementwise and non-decreasing activations (LeakyReLU only with a slope >= 0).
_MONOTONE_TYPES = (
    torch.nn.Identity, torch.nn.ReLU, torch.nn.ReLU6, torch.nn.Sigmoid, torch.nn.Tanh,
)  # fmt: skip


class FirstLinear(NamedTuple):
    """The first linear layer of a network and the network after it.

    ``network(z) == tail(z @ weight.T + bias)`` for every input ``z`` of shape ``[N, in]``.
    """

    weight: Tensor  # [hidden, in]
    bias: Tensor | None  # [hidden]
    tail: Callable[[Tensor], Tensor]  # [N, hidden] -> [N, out]


def _identity(h: Tensor) -> Tensor:
    return h


def split_first_linear(network: torch.nn.Module | Callable) -> FirstLinear | None:
    """Finds the first linear layer of ``network``; ``None`` where we cannot do so exactly.

    Recognised: ``torch.nn.Linear``, ``torch_geometric.nn.Linear`` (once its lazy weight is
    initialised), ``torch.nn.Sequential`` whose first module is recognised (nested too), and
    ``torch_geometric.nn.MLP``. Anything else (subclasses included, whose ``forward`` may
    differ) returns ``None`` and callers fall back to the plain per-edge computation.
    """
    kind = type(network)
    if kind in _LINEAR_TYPES:
        if isinstance(network.weight, UninitializedParameter):
            return None
        return FirstLinear(network.weight, network.bias, _identity)
    if kind is torch.nn.Sequential and len(network) > 0:
        head = split_first_linear(network[0])
        if head is None:
            return None
        rest = list(network)[1:]

        def sequential_tail(h: Tensor) -> Tensor:
            h = head.tail(h)
            for module in rest:
                h = module(h)
            return h

        return FirstLinear(head.weight, head.bias, sequential_tail)
    if kind is MLP:
        first = network.lins[0]
        if type(first) not in _LINEAR_TYPES or isinstance(first.weight, UninitializedParameter):
            return None

        def mlp_tail(h: Tensor) -> Tensor:
            return _mlp_after_first_linear(network, h)

        return FirstLinear(first.weight, first.bias, mlp_tail)
    return None


def _mlp_after_first_linear(mlp: MLP, h: Tensor) -> Tensor:
    """``torch_geometric.nn.MLP.forward`` (PyG 2.6-2.8) resumed after ``lins[0]``.

    Called without ``batch``, as EdgeConv calls its ``nn``; the tests compare it with
    ``MLP.forward`` for every option that changes the order of operations.
    """
    # With plain_last, len(norms) == len(lins) - 1 and the last linear runs after the loop.
    for i, (lin, norm) in enumerate(zip(mlp.lins, mlp.norms, strict=False)):
        if i > 0:
            h = lin(h)
        if mlp.act is not None and mlp.act_first:
            h = mlp.act(h)
        h = norm(h, None, None) if mlp.supports_norm_batch else norm(h)
        if mlp.act is not None and not mlp.act_first:
            h = mlp.act(h)
        h = F.dropout(h, p=mlp.dropout[i], training=mlp.training)
    if mlp.plain_last:
        if len(mlp.lins) > 1:
            h = mlp.lins[-1](h)
        h = F.dropout(h, p=mlp.dropout[-1], training=mlp.training)
    return h


def is_monotone_after_first_linear(network: torch.nn.Module | Callable) -> bool:
    """Whether ``network`` is one linear layer followed only by elementwise non-decreasing
    activations (``Identity``, ``ReLU``, ``ReLU6``, ``LeakyReLU`` with a slope >= 0,
    ``Sigmoid``, ``Tanh``): a ``Linear``, or a ``torch.nn.Sequential`` of one and such
    modules.

    For such a ``tail``, ``max_j tail(a + b_j) = tail(a + max_j b_j)`` (and the same for
    min): float addition rounds monotonically, so the identity holds in floating point too.
    A max-aggregating EdgeConv then reduces the ``[N, H]`` source terms before the tail
    instead of evaluating it on every ``[E, H]`` edge.
    """
    if type(network) in _LINEAR_TYPES:
        return split_first_linear(network) is not None
    if type(network) is not torch.nn.Sequential or len(network) == 0:
        return False
    if type(network[0]) not in _LINEAR_TYPES or split_first_linear(network[0]) is None:
        return False
    return all(_is_monotone(module) for module in list(network)[1:])


def _is_monotone(module: torch.nn.Module) -> bool:
    if type(module) is torch.nn.LeakyReLU:
        return module.negative_slope >= 0
    return type(module) in _MONOTONE_TYPES
