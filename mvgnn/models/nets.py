"""Injected networks: a module's ``net:`` config (``_target_`` + plain values) and its
optimiser, as the Lightning systems take them.

A system saves its ``net`` mapping in its hyperparameters and builds the network from it
(:func:`build_net`), passing the input widths it computes itself (e.g. CRG's visual width from
its descriptor settings) as keyword arguments, so ``load_from_checkpoint(path)`` needs nothing
passed and a baseline is a config with another ``net:``, not a subclass.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from typing import Any

from torch import nn

__all__ = ["build_net", "net_config", "optimizer_factory", "plain"]


def plain(value: Any) -> Any:
    """``value`` with OmegaConf containers and tuples turned into dicts and lists, so that a
    checkpoint's hyperparameters load with ``weights_only=True``."""
    try:
        from omegaconf import DictConfig, ListConfig, OmegaConf

        if isinstance(value, (DictConfig, ListConfig)):
            value = OmegaConf.to_container(value, resolve=True)
    except ImportError:  # pragma: no cover - Hydra is a dependency
        pass
    if isinstance(value, Mapping):
        return {str(k): plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [plain(v) for v in value]
    return value


def net_config(net: Mapping | None, default: Mapping, owner: str) -> dict:
    """The network config of ``owner``: ``default`` when ``net`` is None, ``net`` itself
    when it names a ``_target_``, else ``net``'s settings over ``default``'s (so
    ``net={"hidden_channels": 16}`` resizes the default network)."""
    if net is None:
        return plain(default)
    if not isinstance(net, Mapping):
        raise ValueError(
            f"{owner}: net must be a mapping ({{_target_: ..., **settings}}) or null, got "
            f"{type(net).__name__}"
        )
    net = plain(net)
    if "_target_" not in net:
        net = {**plain(default), **net}
    if not isinstance(net["_target_"], str):
        raise ValueError(f"{owner}: net._target_ {net['_target_']!r} is not a class path")
    return net


def build_net(net: Mapping, owner: str, **inputs) -> nn.Module:
    """The network of config ``net`` (``hydra.utils.instantiate``), with the widths the
    system computes (``inputs``) as keyword arguments; a config that sets one of them too is
    refused (the system's value is the one that fits its inputs)."""
    from hydra.errors import InstantiationException
    from hydra.utils import instantiate

    clash = sorted(set(inputs) & set(net))
    if clash:
        raise ValueError(
            f"{owner}: net sets {clash}, which the module computes from its own settings; "
            "leave them out of net"
        )
    try:
        return instantiate(dict(net), **inputs, _convert_="all")
    except InstantiationException as error:
        cause = error.__cause__
        if isinstance(cause, (ValueError, TypeError)):  # a bad setting: say which, plainly
            raise ValueError(f"{owner}: net ({net['_target_']}): {cause}") from cause
        raise


def optimizer_factory(optimizer: Callable | Mapping | None) -> Callable | None:
    """A partial ``torch.optim`` constructor: ``optimizer`` itself, or built from its config
    (``{_target_: torch.optim.Adam, _partial_: true, lr: ...}``, as the model configs give it,
    which Hydra leaves to the module: they instantiate with ``_recursive_: false`` so that
    ``net:`` reaches the module as a config)."""
    if isinstance(optimizer, Mapping) or type(optimizer).__name__ == "DictConfig":
        from hydra.utils import instantiate

        return instantiate(optimizer)
    return optimizer
