"""The one camera model of mvgnn, and a rig (an ordered set of cameras).

Convention, everywhere in the project (readers convert into it):

* OpenCV pinhole: ``K = [[fx, s, cx], [0, fy, cy], [0, 0, 1]]`` in pixels, with the pixel
  centre of the top-left pixel at (0, 0);
* distortion ``dist = (k1, k2, p1, p2, k3)``, OpenCV's order and model;
* extrinsics world -> camera: ``x_cam = R @ X + t``, ``R`` a rotation, ``X`` and ``t`` in
  millimetres; the camera centre is ``C = -R^T t``;
* ``image_size = (width, height)`` in pixels.

A :class:`Camera` is a tensor container: its fields may carry leading batch dimensions
(``K [..., 3, 3]``, ``dist [..., 5]``, ``R [..., 3, 3]``, ``t [..., 3]``,
``image_size [..., 2]``), so one object holds a single camera or a whole rig ``[V]`` and the
geometry functions broadcast over them like kornia's batched cameras.
"""

from __future__ import annotations

import warnings
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass, field

import torch
from torch import Tensor

__all__ = ["CAMERA_FIELDS", "Camera", "CameraError", "Rig", "look_at_rotation"]


def look_at_rotation(center: Tensor, target: Tensor, up: Tensor | None = None) -> Tensor:
    """World -> camera rotation ``[..., 3, 3]`` of an OpenCV camera (x right, y down,
    z forward) at ``center [..., 3]`` looking at ``target [..., 3]``, with the world ``up``
    direction (default +z) pointing up in the image. ``up`` must not be parallel to the
    viewing direction."""
    forward = target - center
    forward = forward / forward.norm(dim=-1, keepdim=True)
    if up is None:
        up = torch.tensor([0.0, 0.0, 1.0], dtype=center.dtype, device=center.device)
    right = torch.linalg.cross(forward, up.expand_as(forward))
    right = right / right.norm(dim=-1, keepdim=True)
    down = torch.linalg.cross(forward, right)
    return torch.stack([right, down, forward], dim=-2)


class CameraError(ValueError):
    """A camera description that cannot be used; the message names the source and the field."""


#: The fields of the plain camera schema (:meth:`Camera.from_dict`).
CAMERA_FIELDS = ("name", "image_size", "K", "fx", "fy", "cx", "cy", "dist", "R", "t", "center")


def _as_tensor(value, shape_tail: tuple[int, ...], name: str, source: str, dtype) -> Tensor:
    try:
        tensor = torch.as_tensor(value, dtype=dtype)
    except (TypeError, ValueError) as err:
        raise CameraError(f"{source}: field {name!r} is not numeric ({err})") from None
    if tuple(tensor.shape[tensor.dim() - len(shape_tail) :]) != shape_tail or tensor.dim() < len(
        shape_tail
    ):
        raise CameraError(
            f"{source}: field {name!r} has shape {tuple(tensor.shape)}, expected [..., "
            f"{', '.join(map(str, shape_tail))}]"
        )
    return tensor


@dataclass(frozen=True, eq=False)
class Camera:
    """A pinhole camera with OpenCV distortion, world -> camera, millimetres.

    Args:
        K: intrinsics ``[..., 3, 3]`` (px).
        R: rotation world -> camera ``[..., 3, 3]``.
        t: translation world -> camera ``[..., 3]`` (mm); ``x_cam = R @ X + t``.
        dist: distortion ``[..., 5]`` = (k1, k2, p1, p2, k3); zeros when omitted.
        image_size: ``[..., 2]`` = (width, height) in px.
        name: a label (for a batched camera, names are kept by the :class:`Rig`).

    Construct with :meth:`create`, which validates; the plain constructor trusts its input.
    """

    K: Tensor
    R: Tensor
    t: Tensor
    dist: Tensor
    image_size: Tensor
    name: str = field(default="")

    @classmethod
    def create(
        cls,
        K,
        R,
        t,
        dist=None,
        image_size=(0, 0),
        name: str = "",
        *,
        dtype: torch.dtype = torch.float32,
        source: str = "camera",
        rotation_tol: float = 1e-3,
        require_image_size: bool = False,
    ) -> Camera:
        """Validated construction from array-likes.

        Raises :class:`CameraError` naming ``source`` and the field when a shape is wrong, a
        value is not finite, a focal length is not positive, ``K``'s last row is not
        ``(0, 0, 1)`` (a transposed ``K`` has ``(cx, cy, 1)`` there), ``R`` is not a rotation
        (``|R R^T - I| > rotation_tol`` or ``det R < 0``), or ``image_size`` is negative or
        not whole pixels. ``require_image_size``: a size of 0 is an error too (a calibration
        file's camera has a known size; ``(0, 0)`` otherwise means "not given").
        """
        K = _as_tensor(K, (3, 3), "K", source, dtype)
        R = _as_tensor(R, (3, 3), "R", source, dtype)
        t = _as_tensor(t, (3,), "t", source, dtype)
        dist = torch.zeros(5, dtype=dtype) if dist is None else dist
        dist = _as_tensor(dist, (5,), "dist", source, dtype)
        image_size = _as_tensor(image_size, (2,), "image_size", source, torch.float64)
        for fname, value in (("K", K), ("R", R), ("t", t), ("dist", dist)):
            if not torch.isfinite(value).all():
                raise CameraError(f"{source}: field {fname!r} has a NaN or infinite value")
        if (K[..., 0, 0] <= 0).any() or (K[..., 1, 1] <= 0).any():
            raise CameraError(f"{source}: field 'K' has a focal length <= 0, expected fx, fy > 0")
        # Projection reads fx, fy, cx, cy and the skew from the first two rows only: any other
        # lower part would be silently ignored, and a transposed K would put cx, cy there.
        lower = torch.stack([K[..., 1, 0], K[..., 2, 0], K[..., 2, 1], K[..., 2, 2] - 1], -1)
        off = lower.abs().reshape(-1, 4).amax(-1) > 1e-6
        if off.any():
            rows = K.reshape(-1, 3, 3)[int(off.nonzero()[0])]
            raise CameraError(
                f"{source}: field 'K' has the rows {rows[1].tolist()}, {rows[2].tolist()} under "
                "fx; expected [[fx, s, cx], [0, fy, cy], [0, 0, 1]] (a transposed K?)"
            )
        Rd = R.double()
        eye = torch.eye(3, dtype=torch.float64)
        orth_err = (Rd @ Rd.transpose(-1, -2) - eye).abs().amax()
        if orth_err > rotation_tol or (torch.linalg.det(Rd) < 0).any():
            raise CameraError(
                f"{source}: field 'R' is not a rotation (|R R^T - I| = {orth_err:.2e}, "
                f"det = {torch.linalg.det(Rd).min():.4f}); expected an orthonormal matrix, det +1"
            )
        if (image_size < 0).any() or (require_image_size and (image_size == 0).any()):
            raise CameraError(
                f"{source}: field 'image_size' is {image_size.tolist()}, expected the positive "
                "(width, height) of the image in px"
            )
        if (image_size != image_size.round()).any():
            raise CameraError(
                f"{source}: field 'image_size' is {image_size.tolist()}, expected whole pixels "
                "(width, height)"
            )
        return cls(K=K, R=R, t=t, dist=dist, image_size=image_size.to(torch.int64), name=name)

    # --- derived quantities -------------------------------------------------------------
    @property
    def batch_shape(self) -> torch.Size:
        return self.K.shape[:-2]

    @property
    def dtype(self) -> torch.dtype:
        return self.K.dtype

    @property
    def device(self) -> torch.device:
        return self.K.device

    @property
    def center(self) -> Tensor:
        """Camera centre in world coordinates ``[..., 3]`` (mm): ``C = -R^T t``."""
        return -(self.R.transpose(-1, -2) @ self.t.unsqueeze(-1)).squeeze(-1)

    @property
    def extrinsic(self) -> Tensor:
        """``[R | t]`` as ``[..., 3, 4]``."""
        return torch.cat([self.R, self.t.unsqueeze(-1)], dim=-1)

    @property
    def projection_matrix(self) -> Tensor:
        """``P = K [R | t]`` as ``[..., 3, 4]`` (ignores distortion)."""
        return self.K @ self.extrinsic

    @property
    def has_distortion(self) -> bool:
        """Whether any distortion coefficient of any camera of the batch is non-zero."""
        return bool((self.dist != 0).any())

    def to(self, *args, **kwargs) -> Camera:
        """Like ``Tensor.to`` on the float fields (``image_size`` keeps its integer type)."""
        return Camera(
            K=self.K.to(*args, **kwargs),
            R=self.R.to(*args, **kwargs),
            t=self.t.to(*args, **kwargs),
            dist=self.dist.to(*args, **kwargs),
            image_size=self.image_size.to(device=self.K.to(*args, **kwargs).device),
            name=self.name,
        )

    def __getitem__(self, index) -> Camera:
        """Index the batch dimensions: ``rig_camera[2]`` is the third camera."""
        return Camera(
            K=self.K[index],
            R=self.R[index],
            t=self.t[index],
            dist=self.dist[index],
            image_size=self.image_size[index],
            name=self.name,
        )

    def to_dict(self) -> dict:
        """The plain schema of :meth:`from_dict` (single camera), for YAML/JSON."""
        if self.batch_shape != torch.Size([]):
            raise CameraError("to_dict() takes a single camera; iterate over a Rig instead")
        return {
            "name": self.name,
            "image_size": [int(v) for v in self.image_size.tolist()],
            "K": self.K.tolist(),
            "dist": self.dist.tolist(),
            "R": self.R.tolist(),
            "t": self.t.tolist(),
        }

    @classmethod
    def from_dict(
        cls, d: Mapping, *, source: str = "camera", dtype: torch.dtype = torch.float32
    ) -> Camera:
        """A camera from the plain schema users write for their own rig.

        Schema (millimetres, OpenCV convention)::

            name: cam0                       # optional
            image_size: [1920, 1080]         # width, height (px)
            K: [[fx, 0, cx], [0, fy, cy], [0, 0, 1]]   # or fx, fy, cx, cy as separate keys
            dist: [k1, k2, p1, p2, k3]       # optional, zeros by default
            R: [[...], [...], [...]]         # world -> camera rotation
            t: [tx, ty, tz]                  # world -> camera translation, mm
            # or, instead of t: center: [cx, cy, cz]   (camera centre in world, mm)

        A field outside this schema is ignored with a warning (it may be the user's own
        metadata, or a misspelt optional field such as ``distortion`` for ``dist``, which
        would otherwise silently mean no distortion). The image size must be positive.
        """
        if not isinstance(d, Mapping):
            raise CameraError(
                f"{source}: expected a mapping of camera fields, got {type(d).__name__}"
            )
        unknown = [str(k) for k in d if k not in CAMERA_FIELDS]
        if unknown:
            warnings.warn(
                f"{source}: unknown field(s) {unknown} ignored; the camera fields are "
                f"{list(CAMERA_FIELDS)}",
                stacklevel=2,
            )
        if "K" in d:
            K = d["K"]
        else:
            missing = [k for k in ("fx", "fy", "cx", "cy") if k not in d]
            if missing:
                raise CameraError(f"{source}: missing field 'K' (or {', '.join(missing)})")
            K = [[d["fx"], 0.0, d["cx"]], [0.0, d["fy"], d["cy"]], [0.0, 0.0, 1.0]]
        if "R" not in d:
            raise CameraError(f"{source}: missing field 'R'")
        R = _as_tensor(d["R"], (3, 3), "R", source, torch.float64)
        if "t" in d and "center" in d:
            raise CameraError(
                f"{source}: both 't' and 'center' given, expected one of them (t = -R center)"
            )
        if "t" in d:
            t = d["t"]
        elif "center" in d:
            center = _as_tensor(d["center"], (3,), "center", source, torch.float64)
            t = -(R @ center)
        else:
            raise CameraError(f"{source}: missing field 't' (or 'center')")
        if "image_size" not in d:
            raise CameraError(f"{source}: missing field 'image_size' ([width, height] in px)")
        return cls.create(
            K,
            R,
            t,
            d.get("dist"),
            d["image_size"],
            str(d.get("name", "")),
            dtype=dtype,
            source=source,
            require_image_size=True,
        )

    @staticmethod
    def stack(cameras: Sequence[Camera]) -> Camera:
        """Stack single cameras into one batched camera ``[V]``."""
        if len(cameras) == 0:
            raise CameraError("cannot stack an empty list of cameras")
        return Camera(
            K=torch.stack([c.K for c in cameras]),
            R=torch.stack([c.R for c in cameras]),
            t=torch.stack([c.t for c in cameras]),
            dist=torch.stack([c.dist for c in cameras]),
            image_size=torch.stack([c.image_size for c in cameras]),
        )

    def __repr__(self) -> str:
        shape = tuple(self.batch_shape)
        label = f"name={self.name!r}, " if self.name else ""
        return f"Camera({label}batch_shape={shape}, dtype={self.dtype})"


class Rig:
    """An ordered set of named cameras; ``rig.cameras`` is them stacked, ``[V]``.

    Args:
        cameras: the cameras, in view order.
        names: one label per view (defaults to each camera's ``name`` or its index).
    """

    def __init__(self, cameras: Sequence[Camera], names: Sequence[str] | None = None):
        cameras = list(cameras)
        if not cameras:
            raise CameraError("a rig needs at least one camera")
        if names is None:
            names = [c.name or str(i) for i, c in enumerate(cameras)]
        names = [str(n) for n in names]
        if len(names) != len(cameras):
            raise CameraError(f"rig: {len(names)} names for {len(cameras)} cameras")
        if len(set(names)) != len(names):
            raise CameraError(f"rig: camera names are not unique: {names}")
        self._list = [
            Camera(c.K, c.R, c.t, c.dist, c.image_size, name=n)
            for c, n in zip(cameras, names, strict=True)
        ]
        self.names = names
        self.cameras = Camera.stack(self._list)

    def __len__(self) -> int:
        return len(self._list)

    def __iter__(self) -> Iterator[Camera]:
        return iter(self._list)

    def __getitem__(self, key: int | str) -> Camera:
        if isinstance(key, str):
            try:
                key = self.names.index(key)
            except ValueError:
                raise KeyError(f"rig has no camera {key!r}; it has {self.names}") from None
        try:
            return self._list[key]
        except IndexError:
            raise IndexError(
                f"rig has no camera {key}; it has {len(self._list)} (indices 0.."
                f"{len(self._list) - 1}, names {self.names})"
            ) from None

    def subset(self, keys: Sequence[int | str]) -> Rig:
        """A rig of the chosen views, in the given order (names or indices)."""
        chosen = [self[k] for k in keys]
        return Rig(chosen, [c.name for c in chosen])

    def to(self, *args, **kwargs) -> Rig:
        return Rig([c.to(*args, **kwargs) for c in self._list], self.names)

    def to_dict(self) -> dict:
        """``{"cameras": [camera dicts]}``: the plain schema of :meth:`from_dict`."""
        return {"cameras": [c.to_dict() for c in self._list]}

    @classmethod
    def from_dict(
        cls, d: Mapping, *, source: str = "rig", dtype: torch.dtype = torch.float32
    ) -> Rig:
        """A rig from ``{"cameras": [camera, ...]}`` or ``{"cameras": {name: camera, ...}}``.

        Each camera follows :meth:`Camera.from_dict`'s schema.
        """
        if not isinstance(d, Mapping) or "cameras" not in d:
            raise CameraError(f"{source}: missing field 'cameras'")
        entries = d["cameras"]
        if isinstance(entries, Mapping):
            items = [(str(k), v) for k, v in entries.items()]
        elif isinstance(entries, Sequence) and not isinstance(entries, str):
            items = [
                (str(v.get("name", i)) if isinstance(v, Mapping) else str(i), v)
                for i, v in enumerate(entries)
            ]
        else:
            raise CameraError(f"{source}: field 'cameras' must be a list or a mapping")
        if not items:
            raise CameraError(f"{source}: field 'cameras' is empty")
        names = [name for name, _ in items]
        repeated = sorted({name for name in names if names.count(name) > 1})
        if repeated:
            raise CameraError(
                f"{source}: camera name(s) {repeated} repeat, expected unique names "
                f"(the cameras are {names})"
            )
        cams = [
            Camera.from_dict(v, source=f"{source}: cameras[{name!r}]", dtype=dtype)
            for name, v in items
        ]
        return cls(cams, [name for name, _ in items])

    def __repr__(self) -> str:
        return f"Rig({len(self)} cameras: {', '.join(self.names)})"
