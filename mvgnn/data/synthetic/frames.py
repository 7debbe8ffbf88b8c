"""The streaming, seeded dataset of synthetic frames (:class:`SyntheticFrames`) and the
validation scenes of a rig (:func:`validation_scenes`) (see :mod:`mvgnn.data.synthetic`).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np
import torch
from torch import Tensor
from torch.utils.data import IterableDataset, get_worker_info

from mvgnn.data.frame import Evidence2D, Frame
from mvgnn.data.synthetic.scenes import SceneSampler
from mvgnn.geometry import Camera

__all__ = [
    "EvidenceFn",
    "RandomRigFrames",
    "SyntheticFrames",
    "checked_noise_levels",
    "validation_scenes",
]

EvidenceFn = Callable[[Tensor, Camera, object, np.random.Generator], Evidence2D]


def _rank() -> tuple[int, int]:
    """``(rank, world size)`` under torch.distributed, ``(0, 1)`` otherwise."""
    if torch.distributed.is_available() and torch.distributed.is_initialized():
        return torch.distributed.get_rank(), torch.distributed.get_world_size()
    return 0, 1


class SyntheticFrames(IterableDataset):
    """An epoch of ``num_scenes`` synthetic :class:`~mvgnn.data.frame.Frame` s, made on the fly.

    Scene ``i`` of epoch ``e`` is drawn from ``numpy.random.default_rng([seed, e, i])``
    (the sampler first, then the evidence), so it does not depend on how many DataLoader
    workers or DDP ranks share the work, the same seed gives the same scenes, and another
    epoch gives others. Nothing is cached: memory stays flat however long the epoch.

    Sharing: the scene indices are cut into blocks of ``block_size`` (set it to the
    DataLoader's batch size); DDP ranks take every ``world``-th block (the last
    ``num_blocks % world`` blocks are dropped so that every rank steps equally often) and
    DataLoader workers every ``workers``-th block of their rank. Each worker thus yields
    whole batches, so ``len(DataLoader)`` is exact with any number of workers, and the
    DataLoader's round robin over the workers returns the blocks in order.

    The epoch is :attr:`epoch`; ``set_epoch`` sets it. With ``advance_epochs`` (training),
    each pass over the dataset moves its own copy on by one, so that consecutive epochs
    differ even where nobody calls ``set_epoch`` (e.g. persistent DataLoader workers);
    without it (validation), every pass yields the same scenes.

    With a :attr:`transform` (a module's graph transform, :mod:`mvgnn.data.transforms`) the
    dataset yields ``transform(frame, sample_generator(seed, e, i))`` instead of the frame:
    scene, evidence and graph noise are all a function of ``(seed, e, i)``.

    Args:
        sampler: the :class:`SceneSampler` (its cameras are the frames' cameras).
        noise_model: a :class:`~mvgnn.data.noise.DetectionNoiseModel`; the shipped default
            (fitted to real Shelf detections) if None.
        num_scenes: scenes per epoch.
        seed: the run's seed.
        view_names: one label per view, carried by each frame.
        evidence_fn: ``(poses [P, 15, 3], cameras [V], noise_model, generator) ->
            Evidence2D``; :func:`mvgnn.data.noise.synthesize_evidence` if None (given
            false-person poses from the pose bank).
        false_person_pool: how many bank poses to offer the default evidence function for
            its false persons, per scene.
        block_size: scenes per block (see above).
        source: the frames' ``source`` label.
        transform: ``(frame, generator) -> sample``, applied to each frame (None: frames).
        noise_levels: ``(low, high)``: each scene's evidence comes from the noise model
            scaled by a level drawn uniformly in that range from the scene's generator, after
            the scene (:meth:`~mvgnn.data.noise.DetectionNoiseModel.scaled`: 0 a perfect
            detector, 1 the model, 2 twice as noisy), so that a module trained on them meets
            every detector quality between; ``None``: the model as it is.
    """

    def __init__(
        self,
        sampler: SceneSampler,
        noise_model=None,
        *,
        num_scenes: int,
        seed: int = 0,
        epoch: int = 0,
        advance_epochs: bool = True,
        view_names: Sequence[str] | None = None,
        evidence_fn: EvidenceFn | None = None,
        false_person_pool: int = 4,
        block_size: int = 1,
        source: str = "synthetic",
        transform: Callable | None = None,
        noise_levels: Sequence[float] | None = None,
    ):
        super().__init__()
        if num_scenes < 0 or seed < 0 or epoch < 0 or block_size < 1:
            raise ValueError(
                f"SyntheticFrames: num_scenes = {num_scenes}, seed = {seed}, epoch = {epoch}, "
                f"block_size = {block_size}; expected each >= 0 and block_size >= 1"
            )
        if view_names is not None and len(view_names) != sampler.num_views:
            raise ValueError(
                f"SyntheticFrames: {len(view_names)} view names for {sampler.num_views} views"
            )
        if noise_model is None:
            from mvgnn.data.noise import DetectionNoiseModel

            noise_model = DetectionNoiseModel.default()
        self.sampler = sampler
        self.noise_model = noise_model
        self.num_scenes = int(num_scenes)
        self.seed = int(seed)
        self.epoch = int(epoch)
        self.advance_epochs = bool(advance_epochs)
        self.view_names = None if view_names is None else [str(v) for v in view_names]
        self.evidence_fn = evidence_fn
        self.false_person_pool = int(false_person_pool)
        self.block_size = int(block_size)
        self.source = source
        self.transform = transform
        self.noise_levels = checked_noise_levels(noise_levels)

    def _rank_blocks(self) -> range:
        """The blocks of this DDP rank."""
        num_blocks = -(-self.num_scenes // self.block_size)
        rank, world = _rank()
        return range(rank, num_blocks - num_blocks % world if world > 1 else num_blocks, world)

    def _block(self, block: int) -> range:
        return range(block * self.block_size, min(self.num_scenes, (block + 1) * self.block_size))

    def __len__(self) -> int:
        """Scenes per epoch on this rank (all of them without DDP)."""
        return sum(len(self._block(b)) for b in self._rank_blocks())

    def set_epoch(self, epoch: int) -> None:
        self.epoch = int(epoch)

    def generator(self, index: int, epoch: int | None = None) -> np.random.Generator:
        """The generator of scene ``index`` of ``epoch`` (default: the current one)."""
        epoch = self.epoch if epoch is None else int(epoch)
        return np.random.default_rng([self.seed, epoch, int(index)])

    def scene_sampler(self, index: int, epoch: int | None = None) -> SceneSampler:
        """The scene sampler (rig, capture space, people) of scene ``index``: one for all."""
        return self.sampler

    def scene_view_names(self, index: int, epoch: int | None = None) -> list[str] | None:
        """The view names of scene ``index``'s frame: the dataset's ``view_names``."""
        return self.view_names

    def frame(self, index: int, epoch: int | None = None) -> Frame:
        """Scene ``index`` of ``epoch`` (default: the current one) as a frame."""
        sampler = self.scene_sampler(index, epoch)
        rng = self.generator(index, epoch)
        scene = sampler.sample(rng)
        cameras = sampler.cameras
        noise_model = self.noise_model
        if self.noise_levels is not None:
            noise_model = noise_model.scaled(rng.uniform(*self.noise_levels))
        if self.evidence_fn is None:
            from mvgnn.data.noise import synthesize_evidence

            pool = None
            if self.false_person_pool > 0:
                pool = torch.from_numpy(
                    np.asarray(sampler.pose_bank.sample(rng, self.false_person_pool))
                )
            evidence = synthesize_evidence(
                scene.poses, cameras, noise_model, rng, false_person_poses=pool
            )
        else:
            evidence = self.evidence_fn(scene.poses, cameras, noise_model, rng)
        return Frame(
            cameras=cameras,
            evidence=evidence,
            poses=scene.poses,
            person_ids=torch.arange(scene.num_people),
            pose_joints="canonical15",
            space_center=sampler.space_center.clone(),
            space_size=sampler.space_size.clone(),
            view_names=self.scene_view_names(index, epoch),
            index=int(index),
            source=self.source,
        )

    def sample(self, index: int, epoch: int | None = None):
        """What the dataset yields for scene ``index`` of ``epoch``: the frame, or its
        :attr:`transform` drawn from ``sample_generator(seed, epoch, index)``."""
        epoch = self.epoch if epoch is None else int(epoch)
        frame = self.frame(index, epoch)
        if self.transform is None:
            return frame
        from mvgnn.data.transforms import sample_generator

        return self.transform(frame, sample_generator(self.seed, epoch, index))

    def __iter__(self):
        epoch = self.epoch
        if self.advance_epochs:
            self.epoch += 1
        info = get_worker_info()
        worker, workers = (0, 1) if info is None else (info.id, info.num_workers)
        for block in self._rank_blocks()[worker::workers]:
            for index in self._block(block):
                yield self.sample(index, epoch)


class RandomRigFrames(SyntheticFrames):
    """:class:`SyntheticFrames` through random rigs: scenes ``k s .. k s + s - 1`` of an
    epoch (``s = scenes_per_rig``) share the ``k``-th rig of that epoch, drawn by
    ``rig_sampler`` (:class:`~mvgnn.data.synthetic.RigSampler`) from
    ``numpy.random.default_rng([seed, epoch, k, 1])`` with its capture space, so that a
    module trained on them meets a new rig every few scenes; each frame's cameras, space and
    view names (``cam0`` ...) are its rig's.

    Args:
        rig_sampler: draws the rigs.
        scene_settings: keyword arguments of :class:`SceneSampler` (``max_people`` ...).
        scenes_per_rig: consecutive scenes per rig (the capture space costs a floor-grid
            search per rig); a multiple of ``block_size`` keeps each batch on one rig, which
            CRG's dense path needs (one view count a batch).
        pose_bank: as for :class:`SceneSampler`.
        Every other argument as :class:`SyntheticFrames` (its ``sampler`` is the first
        rig's; ``view_names`` does not apply).
    """

    def __init__(
        self,
        rig_sampler,
        noise_model=None,
        *,
        num_scenes: int,
        seed: int = 0,
        scene_settings=None,
        scenes_per_rig: int = 8,
        pose_bank=None,
        **kwargs,
    ):
        if scenes_per_rig < 1:
            raise ValueError(f"RandomRigFrames: scenes_per_rig = {scenes_per_rig}, expected >= 1")
        if kwargs.get("view_names") is not None:
            raise ValueError("RandomRigFrames: each rig names its own views (cam0 ...)")
        self.rig_sampler = rig_sampler
        self.scene_settings = dict(scene_settings or {})
        self.scenes_per_rig = int(scenes_per_rig)
        self.pose_bank = pose_bank
        self._cached: tuple | None = None
        first, _ = self._rig(int(seed), int(kwargs.get("epoch", 0)), 0)
        super().__init__(first, noise_model, num_scenes=num_scenes, seed=seed, **kwargs)

    def _rig(self, seed: int, epoch: int, rig_index: int) -> tuple[SceneSampler, list[str]]:
        """The ``rig_index``-th rig of ``epoch``: its scene sampler and view names (the
        last one kept: consecutive scenes share it)."""
        key = (seed, epoch, rig_index)
        if self._cached is None or self._cached[0] != key:
            rng = np.random.default_rng([seed, epoch, rig_index, 1])
            rig, centre, size = self.rig_sampler.sample_with_space(rng)
            sampler = SceneSampler(rig.cameras, space_center=centre, space_size=size,
                                   pose_bank=self.pose_bank, **self.scene_settings)  # fmt: skip
            self._cached = (key, sampler, list(rig.names))
        return self._cached[1], self._cached[2]

    def _rig_of_scene(self, index: int, epoch: int | None) -> tuple[SceneSampler, list[str]]:
        epoch = self.epoch if epoch is None else int(epoch)
        return self._rig(self.seed, epoch, int(index) // self.scenes_per_rig)

    def scene_sampler(self, index: int, epoch: int | None = None) -> SceneSampler:
        return self._rig_of_scene(index, epoch)[0]

    def scene_view_names(self, index: int, epoch: int | None = None) -> list[str]:
        return list(self._rig_of_scene(index, epoch)[1])


def checked_noise_levels(levels) -> tuple[float, float] | None:
    """``levels`` (``[low, high]``, 0 <= low <= high, or None) as a pair of floats."""
    if levels is None:
        return None
    values = [float(v) for v in levels]
    if len(values) != 2 or not 0.0 <= values[0] <= values[1] or not np.isfinite(values).all():
        raise ValueError(f"noise_levels {list(levels)}, expected [low, high] with 0 <= low <= high")
    return values[0], values[1]


def validation_scenes(
    cameras: Camera,
    space_center: Sequence[float],
    space_size: Sequence[float],
    *,
    num_scenes: int = 100,
    seed: int = 1,
    view_names: Sequence[str] | None = None,
    sampler: SceneSampler | None = None,
    noise_model=None,
) -> list[Frame]:
    """``num_scenes`` synthetic frames through a rig and its capture space, for choosing a
    setting (e.g. a clustering threshold) on scenes of the rig the test frames come from,
    never on the test frames themselves. The sampler's defaults and the validation seed
    (1) of the data configs: through the Shelf rig these are the first scenes of
    ``data=synthetic_shelf``'s validation set."""
    if sampler is None:
        sampler = SceneSampler(cameras, space_center=space_center, space_size=space_size)
    frames = SyntheticFrames(
        sampler, noise_model, num_scenes=num_scenes, seed=seed, advance_epochs=False,
        view_names=None if view_names is None else list(view_names),
        source="synthetic:validation",
    )  # fmt: skip
    return list(frames)
