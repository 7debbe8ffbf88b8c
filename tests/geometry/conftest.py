"""Random rigs for the geometry tests: cameras 3-6 m from the origin looking at it,
1000 x 800 images, fx ~ 1000 px, optional moderate distortion; points within 1 m of it."""

from __future__ import annotations

import pytest
import torch

from mvgnn.geometry.camera import Camera, look_at_rotation


def random_cameras(
    num_views: int,
    *,
    seed: int = 0,
    distortion: bool = True,
    dtype: torch.dtype = torch.float64,
) -> Camera:
    """``num_views`` random cameras stacked, batch shape ``[V]``."""
    gen = torch.Generator().manual_seed(seed)

    def uniform(low, high, *shape):
        return low + (high - low) * torch.rand(shape, generator=gen, dtype=torch.float64)

    cams = []
    for _ in range(num_views):
        azimuth = uniform(0.0, 2 * torch.pi)
        elevation = uniform(-0.5, 0.8)  # rad; never straight down the up axis
        distance = uniform(3000.0, 6000.0)
        direction = torch.stack(
            [
                torch.cos(elevation) * torch.cos(azimuth),
                torch.cos(elevation) * torch.sin(azimuth),
                torch.sin(elevation),
            ]
        )
        centre = distance * direction
        target = uniform(-200.0, 200.0, 3)  # not exactly the origin: no symmetric rigs
        R = look_at_rotation(centre, target)
        fx = uniform(900.0, 1100.0)
        K = torch.tensor(
            [
                [fx, 0.0, uniform(480.0, 520.0)],
                [0.0, fx * uniform(0.98, 1.02), uniform(380.0, 420.0)],
                [0.0, 0.0, 1.0],
            ],
            dtype=torch.float64,
        )
        if distortion:
            dist = torch.stack(
                [
                    uniform(-0.3, 0.1),
                    uniform(-0.1, 0.1),
                    uniform(-1e-3, 1e-3),
                    uniform(-1e-3, 1e-3),
                    uniform(-0.02, 0.02),
                ]
            )
        else:
            dist = torch.zeros(5, dtype=torch.float64)
        cams.append(Camera.create(K, R, -R @ centre, dist, (1000, 800), dtype=dtype))
    return Camera.stack(cams)


def random_points(num_points: int, *, seed: int = 0, dtype=torch.float64) -> torch.Tensor:
    """``[N, 3]`` points (mm) uniformly in the cube of half-side 800 mm around the origin."""
    gen = torch.Generator().manual_seed(1000 + seed)
    return (torch.rand(num_points, 3, generator=gen, dtype=torch.float64) * 1600 - 800).to(dtype)


@pytest.fixture
def make_cameras():
    """Factory: ``make_cameras(V, seed=0, distortion=True, dtype=float64)`` -> Camera ``[V]``."""
    return random_cameras


@pytest.fixture
def make_points():
    """Factory: ``make_points(N, seed=0, dtype=float64)`` -> ``[N, 3]`` mm."""
    return random_points
