"""Rewrites the shipped checkpoints (``mvgnn/assets/checkpoints/*.ckpt``) once, for modules
that take their network from a ``net:`` config: the old network keys of each file's
hyperparameters become its ``net`` (``_target_`` + the network's own settings), the class is
recorded (``mvgnn_module``), the state dict stays as it is (``net.convs.0.nn.0.weight``...).

Run it once from the repository root (it refuses a file already converted)::

    git archive e05b111 mvgnn | tar -x -C /tmp/old   # the code the files were saved with
    PYTHONPATH=/tmp/old python experiments/convert_checkpoints.py --probe /tmp/old_probe.pt
    PYTHONPATH=$PWD python experiments/convert_checkpoints.py --against /tmp/old_probe.pt

The first command runs a fixed input through every shipped module under the old code and
saves the outputs; the second converts and checks that the converted modules give those
outputs bit for bit (``torch.equal``). :func:`probe` is also what
``tests/test_checkpoints.py`` pins numbers of.
"""

from __future__ import annotations

import argparse
import importlib
import io
from pathlib import Path

import torch

CHECKPOINTS = Path(__file__).resolve().parents[1] / "mvgnn" / "assets" / "checkpoints"


def _load(name: str):
    """The shipped module ``name`` as the code on the path builds it (eval mode)."""
    from mvgnn.checkpoints import load_module, module_class, read_checkpoint

    path = CHECKPOINTS / f"{name}.ckpt"
    module, cls = module_class(read_checkpoint(path, name)).rsplit(".", 1)
    return load_module(path, getattr(importlib.import_module(module), cls), name).eval()


@torch.no_grad()
def probe(module) -> torch.Tensor:
    """A fixed input (seeded) through ``module``'s network, flattened to one vector."""
    net, g = module.net, torch.Generator().manual_seed(0)
    kind = type(net).__name__
    if kind == "MMGNet":
        x = torch.randn(12, net.convs[0].in_channels, generator=g)
        edge_index = torch.randint(0, 12, (2, 40), generator=g)
        return net(x, edge_index, torch.rand(40, 1, generator=g)).flatten()
    if kind in ("CRGNet", "MLPBaselineNet"):
        width = net.visual[0].in_features if kind == "CRGNet" else module.offsets.shape[0] * 16
        batch, views = 7, 5
        x = torch.randn(batch, views, width, generator=g)
        xyz = torch.randn(batch, views, 3, generator=g)
        score = torch.rand(batch, views, 1, generator=g)
        mask = torch.rand(batch, views, generator=g) > 0.3
        mask[0] = True
        return net.forward_dense(x, xyz, score, mask).flatten()
    if kind == "PRGNet":
        joints, views = net.num_joints, 4
        n = joints * views
        edge_index = torch.randint(0, n, (2, 200), generator=g)
        edge_attr = torch.nn.functional.one_hot(torch.randint(0, 2, (200,), generator=g), 2)
        offsets, logits = net(
            torch.randn(n, net.visual[0].in_features, generator=g),
            torch.arange(joints).repeat(views), torch.randn(n, 3, generator=g),
            torch.rand(n, generator=g) > 0.2, edge_index, edge_attr.float(),
            torch.arange(joints).repeat(views),
            torch.randint(0, joints, (2, 28), generator=g), joints,
            torch.rand(n, 2, generator=g), torch.randn(n, 7, generator=g),
        )  # fmt: skip
        return torch.cat([offsets.flatten(), logits])
    if kind == "V2VNet":
        side = 2 * net.pooling_factor
        return net(torch.rand(2, net.in_channels, side, side, side, generator=g)).flatten()
    raise TypeError(f"probe: no fixed input for a {kind}")


def probe_all() -> dict[str, torch.Tensor]:
    """:func:`probe` of every shipped module."""
    from mvgnn.assets import SHIPPED_CHECKPOINTS

    return {name: probe(_load(name)) for name in sorted(SHIPPED_CHECKPOINTS)}


def convert(path: Path) -> bool:
    """Rewrites ``path`` with converted hyperparameters; False where it already is."""
    from mvgnn.legacy_checkpoints import is_legacy, upgraded

    checkpoint = torch.load(path, map_location="cpu", weights_only=True)
    if not is_legacy(checkpoint):
        return False
    checkpoint = upgraded(checkpoint)
    buffer = io.BytesIO()
    torch.save(checkpoint, buffer)
    path.write_bytes(buffer.getvalue())
    return True


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    group = parser.add_mutually_exclusive_group(required=True)
    group.add_argument("--probe", type=Path, help="save probe outputs here (the old code)")
    group.add_argument("--against", type=Path, help="convert, then compare with these outputs")
    args = parser.parse_args()
    if args.probe:
        torch.save(probe_all(), args.probe)
        return
    before = torch.load(args.against, weights_only=True)
    for path in sorted(CHECKPOINTS.glob("*.ckpt")):
        size = path.stat().st_size
        done = convert(path)
        print(f"{path.name}: {'converted' if done else 'already converted'}, "
              f"{size} -> {path.stat().st_size} bytes")  # fmt: skip
    after = probe_all()
    for name, values in before.items():
        if not torch.equal(values, after[name]):
            raise SystemExit(f"{name}: the converted module's outputs differ")
        print(f"{name}: {values.numel()} outputs bit-identical")


if __name__ == "__main__":
    main()
