"""Training graphs as dataset transforms (mvgnn.data.transforms and the modules' transforms):
the same samples in one process, with DataLoader workers, on DDP ranks and in a notebook."""

from __future__ import annotations

import pickle

import pytest
import torch
from torch.utils.data import DataLoader, DistributedSampler
from torch_geometric.data import Batch

import mvgnn.data.synthetic.frames as synthetic
from mvgnn.data.datamodules import SyntheticDataModule
from mvgnn.data.transforms import TransformedFrames, sample_generator, sample_seed
from mvgnn.models.crg import CRGModule
from mvgnn.models.mmg import MMGModule
from mvgnn.models.prg import PRGModule
from mvgnn.models.volumetric import VolumetricPoseModule
from mvgnn.models.volumetric_detector import VolumetricPersonDetector

pytestmark = pytest.mark.filterwarnings("ignore:Your `IterableDataset` has `__len__` defined")

MODULES = {
    "mmg": lambda: MMGModule(descriptor_radii_px=(24.0,), descriptor_directions=4),
    "crg": lambda: CRGModule(descriptor_radii_px=(24.0,), descriptor_directions=4,
                             queries_per_frame=32, seed_fraction=0.25),
    "prg": lambda: PRGModule(descriptor_radii_px=(16.0,), descriptor_directions=4,
                             pose_jitter=20.0, false_proposals=1),
    "volumetric": lambda: VolumetricPoseModule(bins=8, net={"widths": (8, 16)}),
    "volumetric_detector": lambda: VolumetricPersonDetector(
        bins=[16, 16, 8], net={"widths": [8, 16]}, train_crop=[8, 8, 4]
    ),
}  # fmt: skip


@pytest.fixture(scope="module")
def data() -> SyntheticDataModule:
    return SyntheticDataModule("shelf", train_size=8, val_size=4, batch_size=2,
                               sampler={"max_people": 3})  # fmt: skip


def _fields(batch: Batch) -> dict:
    return {key: batch[key] for key in sorted(batch.keys())}


def assert_same(a: Batch, b: Batch) -> None:
    """The same fields, bit for bit."""
    fa, fb = _fields(a), _fields(b)
    assert fa.keys() == fb.keys()
    for key, value in fa.items():
        if isinstance(value, torch.Tensor):
            assert value.dtype == fb[key].dtype and torch.equal(value, fb[key]), key
        else:
            assert value == fb[key], key


def _batches(data: SyntheticDataModule, module, *, workers: int = 0, passes: int = 1) -> list:
    data.graph_transforms = module.graph_transform
    data.num_workers = workers
    try:
        loader = data.train_dataloader()
        return [list(loader) for _ in range(passes)]
    finally:
        data.graph_transforms, data.num_workers = None, 0


def test_sample_seed_is_a_stable_mix_of_seed_epoch_and_index():
    seeds = {sample_seed(s, e, i) for s in range(3) for e in range(3) for i in range(3)}
    assert len(seeds) == 27 and all(0 <= s < 2**63 for s in seeds)
    # Not Python's hash: the same number in every process and on every machine.
    assert sample_seed(0, 0, 0) == sample_seed(0, 0, 0) == 5932236286490112600
    a, b = sample_generator(1, 2, 3), sample_generator(1, 2, 3)
    assert torch.equal(torch.rand(4, generator=a), torch.rand(4, generator=b))
    with pytest.raises(ValueError, match=">= 0"):
        sample_seed(0, -1, 0)


@pytest.mark.parametrize("kind", sorted(MODULES))
def test_the_datamodule_yields_what_the_module_builds_from_the_frames(data, kind):
    """Training batches are ready PyG batches, a pure function of (seed, epoch, index): the
    notebook path (frames_to_batch of the same frames) gives the very same tensors, and the
    transform survives pickling (it goes to the workers) unchanged."""
    module = MODULES[kind]()
    transform = module.graph_transform("train")
    assert not any(isinstance(v, torch.nn.Module) for v in vars(transform).values())
    frames = [data.dataset("train").frame(i, 0) for i in range(2)]
    (batches,) = _batches(data, module)
    assert isinstance(batches[0], Batch) and len(batches) == 4
    seed = data.seeds["train"]
    assert_same(batches[0], module.frames_to_batch(frames, training=True, epoch=0, seed=seed))
    copy = pickle.loads(pickle.dumps(transform))
    for frame in frames:
        a = transform(frame, sample_generator(seed, 0, frame.index))
        b = copy(frame, sample_generator(seed, 0, frame.index))
        assert_same(Batch.from_data_list([a]), Batch.from_data_list([b]))
    # Validation compares like with like: epoch 0 whatever the trainer's epoch.
    val = module.frames_to_batch(frames, training=False, seed=seed)
    assert_same(val, module.frames_to_batch(frames, training=False, epoch=3, seed=seed))


@pytest.mark.parametrize("kind", ["crg", "prg"])
def test_workers_make_exactly_the_batches_one_process_makes(data, kind):
    module = MODULES[kind]()
    one = _batches(data, module, workers=0, passes=2)
    two = _batches(data, module, workers=2, passes=2)
    for first, second in zip(one, two, strict=True):
        assert len(first) == len(second) == 4
        for a, b in zip(first, second, strict=True):
            assert_same(a, b)
    # The second pass is epoch 1 (the loader sets the epoch before its workers start): new
    # draws, the same in both.
    assert not torch.equal(one[0][0].xyz if kind == "crg" else one[0][0].target,
                           one[1][0].xyz if kind == "crg" else one[1][0].target)  # fmt: skip
    frames = [data.dataset("train").frame(i, 1) for i in range(2)]
    seed = data.seeds["train"]
    assert_same(two[1][0], module.frames_to_batch(frames, training=True, epoch=1, seed=seed))


def test_ddp_ranks_together_make_what_one_process_makes(data, monkeypatch):
    """Each of two ranks takes every other block of scenes; interleaved, their batches are
    one process's, tensor for tensor."""
    module = MODULES["crg"]()
    (single,) = _batches(data, module)
    ranks = []
    for rank in range(2):
        monkeypatch.setattr(synthetic, "_rank", lambda rank=rank: (rank, 2))
        (batches,) = _batches(data, module)
        ranks.append(batches)
    monkeypatch.undo()
    assert [len(b) for b in ranks] == [2, 2]
    interleaved = [b for pair in zip(*ranks, strict=True) for b in pair]
    for a, b in zip(single, interleaved, strict=True):
        assert_same(a, b)


def test_map_style_frames_under_a_distributed_sampler(data):
    """A map-style set of frames (Panoptic's, Shelf's) is seeded by each frame's index, so
    the union over DistributedSampler shards is the one-process set, with any workers."""
    frames = [data.dataset("val").frame(i) for i in range(4)]
    dataset = TransformedFrames(frames, MODULES["mmg"]().graph_transform("train"), seed=5)
    one = {frames[k].index: dataset[k] for k in range(len(frames))}
    seen = {}
    for rank in range(2):
        sampler = DistributedSampler(dataset, num_replicas=2, rank=rank, shuffle=False)
        loader = DataLoader(dataset, sampler=sampler, batch_size=None, num_workers=rank)
        for k, sample in zip(sampler, loader, strict=True):
            seen[frames[k].index] = sample
    assert sorted(seen) == sorted(one)
    for index, sample in one.items():
        assert_same(Batch.from_data_list([sample]), Batch.from_data_list([seen[index]]))


def test_crg_training_graphs_have_no_edges_the_search_path_keeps_them(data):
    from mvgnn.models.crg import query_batch

    module = MODULES["crg"]()
    frame = data.dataset("train").frame(0)
    batch = module.training_batch([frame])
    assert batch.edge_index.shape == (2, 0)  # training runs the dense network
    graphs = query_batch(frame, torch.zeros(3, 3), module.offsets)
    assert graphs.edge_index.shape[1] > 0  # a caller asking for the sparse path gets edges


def test_loaders_yield_frames_without_a_module_and_for_predict(data):
    assert data.transform("train") is None
    data.graph_transforms = MODULES["mmg"]().graph_transform
    try:
        assert data.transform("predict") is None
        assert isinstance(next(iter(data.predict_dataloader()))[0], synthetic.Frame)
        assert isinstance(next(iter(data.val_dataloader())), Batch)
    finally:
        data.graph_transforms = None
    # The cached sets stay sets of frames for other users.
    assert isinstance(next(iter(data.dataset("train"))), synthetic.Frame)
