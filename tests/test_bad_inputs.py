"""The bad-input matrix: every bad calibration, detections file, config and view
count a user can hand mvgnn, through the public entry point they would hand it to.

Each :class:`Case` builds one bad input from a valid one (``make``: rigs written by
:func:`~mvgnn.data.readers.write_rig_yaml` or from the shipped Shelf rig, detections by
:func:`~mvgnn.data.readers.write_detections` from a synthetic scene, then corrupted), feeds it
to the entry point (``run``) and states what must come out (``expect``):

* :class:`Raises`: that exception, its message matching ``match`` (what was expected) and,
  where the input is a file, naming the file's full path; ``after`` checks that nothing was
  left half-written;
* :class:`Fallback`: the input is usable: one warning matching ``warning`` (``None``: the
  fallback is silent and documented) and ``check`` asserts the documented fallback.

``experiments/bad_input_matrix.py`` runs the same :data:`CASES` and writes what each produced
to ``experiments/results/bad_inputs.md``.
"""

from __future__ import annotations

import copy
import functools
import json
import math
import shutil
import tempfile
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import torch
import yaml
from hydra.errors import ConfigCompositionException, InstantiationException

from mvgnn.assets import rig_path
from mvgnn.data.readers import (
    DetectionSequence,
    ReaderError,
    load_shipped_rig,
    read_detections,
    read_rig,
    read_rig_or_shipped,
    write_detections,
    write_rig_yaml,
)
from mvgnn.geometry import Camera, Rig

Made = dict[str, Any]


@dataclass(frozen=True)
class Raises:
    """The entry point raises ``error`` with a message matching ``match`` (``re.search``);
    if the made input has a ``"file"``, the message names its full path. ``after(made)``
    asserts what must (not) be on disk afterwards."""

    error: type[BaseException] | tuple[type[BaseException], ...]
    match: str
    after: Callable[[Made], None] | None = None


@dataclass(frozen=True)
class Fallback:
    """The input is usable: one warning matching ``warning`` (``None``: silent, as
    documented), and ``check(result, made)`` asserts the documented fallback, which
    ``description`` states in words."""

    warning: str | None
    check: Callable[[Any, Made], None]
    description: str


@dataclass(frozen=True)
class Case:
    """One bad input: its name (the test id), the public entry point it goes through, how
    to build it in a folder, how to run it, and the expected outcome. ``not_fixed``: the
    reason the entry point does not behave so yet (the fix lies in a file owned elsewhere);
    the test is then a strict xfail."""

    name: str
    entry: str
    make: Callable[[Path], Made]
    run: Callable[[Made], Any]
    expect: Raises | Fallback
    not_fixed: str | None = field(default=None)


# --- valid inputs ---------------------------------------------------------------------------
SHELF_SIZE = (1032, 776)
PANOPTIC_NAMES = ("00_03", "00_06", "00_12", "00_13", "00_23")


@functools.cache
def _rig() -> Rig:
    return load_shipped_rig("shelf")


@functools.cache
def _scene_frames() -> tuple:
    from mvgnn.data.datamodules import SyntheticDataModule

    scenes = SyntheticDataModule("shelf", test_size=2).dataset("test")
    return tuple(scenes.frame(i) for i in range(2))


@functools.cache
def _sequence() -> DetectionSequence:
    from mvgnn.data.user_frames import frames_to_detections

    return frames_to_detections(_scene_frames())


def _calibration(fmt: str):
    """The Shelf rig as the parsed content of a calibration file of format ``fmt``."""
    rig = _rig()
    if fmt == "mvgnn":
        return rig.to_dict()
    if fmt == "voxelpose":
        return json.loads(rig_path("shelf").read_text())
    if fmt == "4d_association":
        return {
            name: {
                "K": cam.K.double().flatten().tolist(),
                "RT": torch.cat([cam.R.double(), cam.t.double()[:, None] / 1000], 1)
                .flatten()
                .tolist(),
                "imgSize": cam.image_size.tolist(),
                "distCoeff": cam.dist.double().tolist(),
            }
            for name, cam in zip(rig.names, rig, strict=True)
        }
    if fmt == "panoptic":
        cams = [
            {"name": name, "type": "hd", "resolution": cam.image_size.tolist(),
             "K": cam.K.double().tolist(), "distCoef": cam.dist.double().tolist(),
             "R": cam.R.double().tolist(), "t": (cam.t.double()[:, None] / 10).tolist()}
            for name, cam in zip(PANOPTIC_NAMES, rig, strict=True)
        ]  # fmt: skip
        return {"calibDataSource": "synthetic", "cameras": cams}
    raise AssertionError(fmt)


def rig_case_file(
    fmt: str,
    file_name: str,
    edit: Callable[[Any], None] | None = None,
    text: Callable[[str], str] | None = None,
    **read_kwargs,
) -> Callable[[Path], Made]:
    """``make`` of a calibration file: the valid file of ``fmt`` (mvgnn YAML through
    ``write_rig_yaml``), its parsed content changed by ``edit``, its text by ``text``."""

    def make(folder: Path) -> Made:
        path = folder / file_name
        if fmt == "mvgnn" and path.suffix == ".yaml":
            write_rig_yaml(_rig(), path)
            body = path.read_text()
            if edit is not None:
                data = yaml.safe_load(body)
                edit(data)
                body = yaml.safe_dump(data, sort_keys=False)
        else:
            data = _calibration(fmt)
            if edit is not None:
                edit(data)
            body = json.dumps(data, indent=1)
        path.write_text(text(body) if text is not None else body)
        return {"file": path, "read_kwargs": read_kwargs}

    return make


def run_read_rig(made: Made) -> Rig:
    return read_rig(made["file"], **made["read_kwargs"])


def _scale_R(factor: float) -> Callable[[Any], None]:
    def edit(data):
        cam = data["cameras"][1]
        cam["R"] = (factor * np.asarray(cam["R"])).tolist()

    return edit


def _set_K(row: int, col: int, value: float) -> Callable[[Any], None]:
    def edit(data):
        data["cameras"][1]["K"][row][col] = value

    return edit


def _transpose_K(data) -> None:
    data["cameras"][1]["K"] = np.asarray(data["cameras"][1]["K"]).T.tolist()


def _rename_field(old: str, new: str) -> Callable[[Any], None]:
    def edit(data):
        cam = data["cameras"][1]
        cam[new] = cam.pop(old)
        if old == "dist":
            cam[new] = [-0.2, 0.05, 0.0, 0.0, 0.0]

    return edit


def _add_centre(data) -> None:
    data["cameras"][1]["center"] = [0.0, 0.0, 2000.0]


def _repeat_name(data) -> None:
    data["cameras"][2]["name"] = data["cameras"][1]["name"]


def _drop_camera(data) -> None:
    del data["cameras"][4]


def _voxelpose(key: str, value) -> Callable[[Any], None]:
    def edit(data):
        data["1"][key] = value

    return edit


def _four_d(key: str, change: Callable[[list], list]) -> Callable[[Any], None]:
    def edit(data):
        data["2"][key] = change(data["2"][key])

    return edit


def _panoptic_K_2x2(data) -> None:
    data["cameras"][2]["K"] = [[1000.0, 0.0], [0.0, 1000.0]]


def _panoptic_drop(data) -> None:
    del data["cameras"][2]


def _half(text: str) -> str:
    return text[: len(text) // 2]


def _third(text: str) -> str:
    return text[: len(text) // 3]


def _unclosed_bracket(text: str) -> str:
    return text.replace("K:", "K: [", 1)


def _single_quotes(text: str) -> str:
    return text.replace('"', "'", 4)


# --- detections -----------------------------------------------------------------------------
def _detections_json() -> dict:
    """The valid detections file's content (two synthetic Shelf scenes, canonical15)."""
    return copy.deepcopy(_valid_detections_json())


@functools.cache
def _valid_detections_json() -> dict:
    folder = Path(tempfile.mkdtemp(prefix="mvgnn_bad_inputs_"))
    try:
        path = write_detections(folder / "detections.json", _sequence())
        return json.loads(path.read_text())
    finally:
        shutil.rmtree(folder)


def _detected(data: dict, frame: int = 0, view: str = "1") -> tuple[int, int]:
    """(person, joint) of a confidently detected joint of ``view`` in ``frame``."""
    for p, person in enumerate(data["frames"][frame][view]):
        for j, row in enumerate(person):
            if row[2] >= 0.5:
                return p, j
    raise AssertionError(f"no detected joint in frame {frame}, view {view}")


def detections_case(
    edit: Callable[[dict], None] | None = None,
    text: Callable[[str], str] | None = None,
    rig_edit: Callable[[Any], None] | None = None,
    file_name: str = "detections.json",
    **load_kwargs,
) -> Callable[[Path], Made]:
    """``make`` of a (bad) detections file next to a valid mvgnn rig YAML."""

    def make(folder: Path) -> Made:
        rig_file = rig_case_file("mvgnn", "rig.yaml", edit=rig_edit)(folder)["file"]
        data = _detections_json()
        if edit is not None:
            edit(data)
        # json.dumps writes NaN / Infinity tokens (Python's reader accepts them, as ours does).
        body = json.dumps(data)
        path = folder / file_name
        path.write_text(text(body) if text is not None else body)
        return {"file": path, "rig": rig_file, "load_kwargs": load_kwargs, "data": data}

    return make


def run_load_user_frames(made: Made):
    from mvgnn.data.user_frames import load_user_frames

    return load_user_frames(made["rig"], made["file"], **made["load_kwargs"])


def run_read_detections(made: Made) -> DetectionSequence:
    return read_detections(made["file"])


def _set_value(frame: int, view: str, column: int, value) -> Callable[[dict], None]:
    def edit(data):
        p, j = _detected(data, frame, view)
        data["frames"][frame][view][p][j][column] = value

    return edit


def _outside_image(data: dict) -> None:
    p, j = _detected(data, 0, "1")
    data["frames"][0]["1"][p][j][:2] = [SHELF_SIZE[0] + 500.0, 100.0]
    p, j = _detected(data, 1, "2")
    data["frames"][1]["2"][p][j][:2] = [-3.0, 100.0]


def _extra_joint(data: dict) -> None:
    data["frames"][0]["1"][0].append([10.0, 20.0, 0.5])


def _declare(skeleton: str) -> Callable[[dict], None]:
    def edit(data):
        data["skeleton"] = skeleton

    return edit


def _leave_out_view(data: dict) -> None:
    del data["frames"][1]["3"]


def _one_view(data: dict) -> None:
    data["views"] = ["0"]
    for frame in data["frames"]:
        for view in ("1", "2", "3", "4"):
            frame.pop(view, None)


def _normalise(data: dict) -> None:
    for frame in data["frames"]:
        for view in data["views"]:
            for person in frame.get(view, []):
                for row in person:
                    row[0] /= SHELF_SIZE[0]
                    row[1] /= SHELF_SIZE[1]


def _repeat_index(data: dict) -> None:
    data["frames"][1]["index"] = data["frames"][0]["index"]


def openpose_case(values_per_person: int = 75, drop: tuple[str, int] | None = None):
    """``make`` of an OpenPose ``--write_json`` folder of the rig's 5 views x 3 frames
    (BODY_25, or ``values_per_person`` numbers a person), without frame ``drop[1]`` of view
    ``drop[0]``."""

    def make(folder: Path) -> Made:
        root = folder / "openpose"
        rng = np.random.default_rng(0)
        for view in ("0", "1", "2", "3", "4"):
            (root / view).mkdir(parents=True)
            for f in range(3):
                if drop == (view, f):
                    continue
                xy = rng.uniform(50, 700, (values_per_person // 3, 2))
                rows = np.c_[xy, rng.uniform(0.3, 1.0, (len(xy), 1))]
                people = [{"pose_keypoints_2d": rows.ravel().tolist()}]
                name = f"cam{view}_{f:012d}_keypoints.json"
                (root / view / name).write_text(json.dumps({"version": 1.3, "people": people}))
        rig_file = rig_case_file("mvgnn", "rig.yaml")(folder)["file"]
        # What an error must name: the bad file, the view lacking a frame, or the folder.
        named = root if values_per_person == 75 else root / "0" / "cam0_000000000000_keypoints.json"
        return {"file": root, "named": named, "rig": rig_file, "load_kwargs": {}}

    return make


def run_load_openpose(made: Made):
    from mvgnn.data.user_frames import load_user_frames

    return load_user_frames(made["rig"], made["file"], **made["load_kwargs"])


@functools.cache
def _valid_keypoint_count() -> int:
    from mvgnn.data.user_frames import load_user_frames

    frames = load_user_frames(_rig(), _sequence())
    return sum(int(f.evidence.keypoints.shape[0]) for f in frames)


def check_outside_dropped(frames, made: Made) -> None:
    inside = 0
    for frame in frames:
        ev = frame.evidence
        size = frame.cameras.image_size[ev.keypoint_view].to(ev.keypoints.dtype)
        xy = ev.keypoints[:, :2]
        assert ((xy >= 0) & (xy < size)).all(), "a joint outside its image survived"
        inside += int(ev.keypoints.shape[0])
    assert inside == _valid_keypoint_count() - 2  # exactly the two moved joints


def check_view_left_out(frames, made: Made) -> None:
    view = frames[1].view_names.index("3")
    assert not (frames[1].evidence.keypoint_view == view).any()
    assert (frames[0].evidence.keypoint_view == view).any()  # only frame 1 lost it
    assert [f.num_views for f in frames] == [5, 5]


def check_coco18(sequence: DetectionSequence, made: Made) -> None:
    assert sequence.skeleton == "coco18" and len(sequence.frames) == 3
    assert sequence.frames[0][0].shape == (1, 18, 3)


def check_frame_without_view(frames, made: Made) -> None:
    five = ["0", "1", "2", "3", "4"]
    assert [f.view_names for f in frames] == [five, ["0", "2", "3", "4"], five]


def check_score_clamped(sequence: DetectionSequence, made: Made) -> None:
    p, j = made["where"]
    view = sequence.views.index("1")
    assert sequence.frames[0][view][p, j, 2] == 1.0
    assert max(float(pose[..., 2].max()) for f in sequence.frames for pose in f if pose.size) <= 1


def _score_102(data: dict) -> None:
    _set_value(0, "1", 2, 1.02)(data)


def make_score_102(folder: Path) -> Made:
    made = detections_case(_score_102)(folder)
    made["where"] = _detected(made["data"], 0, "1")
    return made


def check_unknown_field_ignored(rig: Rig, made: Made) -> None:
    assert len(rig) == 5
    assert not rig[1].has_distortion  # "distortion" is not "dist": no distortion read
    torch.testing.assert_close(rig.cameras.R, _rig().cameras.R)


# --- configs (Hydra compose of conf/, as the console scripts do) ----------------------------
def compose(config: str, overrides: list[str]):
    from hydra import compose as hydra_compose
    from hydra import initialize_config_module
    from hydra.core.global_hydra import GlobalHydra

    GlobalHydra.instance().clear()
    try:
        with initialize_config_module(config_module="mvgnn.conf", version_base="1.3"):
            return hydra_compose(config, overrides)
    finally:
        GlobalHydra.instance().clear()


def config_case(config: str, *overrides: str) -> Callable[[Path], Made]:
    def make(folder: Path) -> Made:
        return {"config": config, "overrides": list(overrides), "folder": folder}

    return make


def run_compose(made: Made):
    return compose(made["config"], made["overrides"])


def run_instantiate_model(made: Made):
    from hydra.utils import instantiate

    return instantiate(compose(made["config"], made["overrides"]).model)


def run_instantiate_data(made: Made):
    from hydra.utils import instantiate

    return instantiate(compose(made["config"], made["overrides"]).data)


def run_pipeline_from_config(made: Made):
    from mvgnn.pipeline import build_pipeline, pipeline_settings

    return build_pipeline(pipeline_settings(compose(made["config"], made["overrides"])))


def settings_case(**settings) -> Callable[[Path], Made]:
    def make(folder: Path) -> Made:
        return {"settings": settings}

    return make


def run_build_pipeline(made: Made):
    from mvgnn.pipeline import build_pipeline

    return build_pipeline(made["settings"])


INFER = ["rig=shelf", "detections=detections.json", "pictures=0", "progress=false"]


# --- view counts ----------------------------------------------------------------------------
def frame_case(views: list[int], **settings) -> Callable[[Path], Made]:
    def make(folder: Path) -> Made:
        return {"frame": _scene_frames()[0].subset_views(views), "settings": settings}

    return make


def run_pipeline_on_frame(made: Made):
    from mvgnn.pipeline import build_pipeline

    return build_pipeline(made["settings"])(made["frame"])


# --- outputs: nothing half-written ----------------------------------------------------------
def _unchecked_nan_rig() -> Rig:
    """The Shelf rig with camera 2's t NaN, built with the trusting constructor."""
    cams = list(_rig())
    bad = cams[2]
    cams[2] = Camera(bad.K, bad.R, torch.full_like(bad.t, math.nan), bad.dist, bad.image_size)
    return Rig(cams, _rig().names)


def make_existing_rig_file(folder: Path) -> Made:
    path = write_rig_yaml(_rig(), folder / "rig.yaml")
    return {"file": path, "before": path.read_bytes(), "rig": _unchecked_nan_rig()}


def run_write_rig_yaml(made: Made):
    return write_rig_yaml(made["rig"], made["file"])


def after_old_file_kept(made: Made) -> None:
    path = made["file"]
    assert path.read_bytes() == made["before"], "the old file was changed"
    assert sorted(p.name for p in path.parent.iterdir()) == [path.name], "a temporary file"


def make_detections_over_folder(folder: Path) -> Made:
    target = folder / "detections.json"
    target.mkdir()  # os.replace onto a folder fails after the temporary file is written
    return {"file": target, "sequence": _sequence()}


def run_write_detections(made: Made):
    return write_detections(made["file"], made["sequence"])


def after_no_temporary_file(made: Made) -> None:
    parent = made["file"].parent
    assert sorted(p.name for p in parent.iterdir()) == [made["file"].name]
    assert not any(made["file"].iterdir())


def make_rig_into_missing_folder(folder: Path) -> Made:
    return {"file": folder / "missing" / "rig.yaml", "rig": _rig(), "folder": folder}


def after_nothing_created(made: Made) -> None:
    assert not any(made["folder"].iterdir())


def _rename_view(data: dict) -> None:
    data["views"][2] = "7"
    for frame in data["frames"]:
        if "2" in frame:
            frame["7"] = frame.pop("2")


def make_infer_bad_detections(folder: Path) -> Made:
    made = detections_case(_rename_view)(folder)
    made["output"] = folder / "run"
    return made


def make_infer_truncated_file(folder: Path) -> Made:
    """The valid scenes as an OpenPose BODY_25 folder, frame 1 of camera '2' truncated."""
    import mvgnn.pipeline  # noqa: F401 - PyG's import-time warnings are not the case's
    from mvgnn.data.readers import DetectionFrame, write_openpose_folder
    from tests._people import canonical_as_body25

    sequence = _sequence()
    frames = [
        DetectionFrame(f, {v: canonical_as_body25(p) for v, p in zip(sequence.views, people)})
        for f, people in enumerate(sequence.frames + sequence.frames[:1])
    ]  # fmt: skip
    root = write_openpose_folder(folder / "openpose", frames, sequence.views, prefix="cam")
    bad = root / "2" / "cam_000000000001_keypoints.json"
    bad.write_text(bad.read_text()[:40])
    rig_file = rig_case_file("mvgnn", "rig.yaml")(folder)["file"]
    return {"file": root, "rig": rig_file, "named": bad, "output": folder / "run"}


def check_infer_went_on(summary: dict, made: Made) -> None:
    from mvgnn.io import read_poses

    assert summary["frames"] == 3 and summary["problems"] == 1
    frames = read_poses(made["output"] / "poses.json").frames
    five = ("0", "1", "2", "3", "4")
    assert [f.views for f in frames] == [five, ("0", "1", "3", "4"), five]


def run_infer(made: Made):
    from mvgnn.infer import infer

    cfg = compose("infer", [f"rig={made['rig']}", f"detections={made['file']}", "pictures=0",
                            "progress=false", "pipeline=epi_tri", "threshold=0.8"])  # fmt: skip
    cfg.paths.output_dir = str(made["output"])
    return infer(cfg)


def run_infer_config(made: Made):
    from mvgnn.infer import infer

    return infer(run_compose(made))


def after_no_output(made: Made) -> None:
    assert not made["output"].exists(), "mvgnn-infer created its output folder"


# --- the matrix -----------------------------------------------------------------------------
YAML_ERROR = r"line \d+, column \d+: not valid YAML"
JSON_ERROR = r"line \d+, column \d+: not valid JSON"
VP = {"image_size": SHELF_SIZE}


CASES: list[Case] = [
    # --- calibration files: each format malformed and truncated ---------------------------
    Case("calibration mvgnn yaml: malformed (unclosed bracket)", "read_rig",
         rig_case_file("mvgnn", "malformed.yaml", text=_unclosed_bracket), run_read_rig,
         Raises(ReaderError, YAML_ERROR)),
    Case("calibration mvgnn yaml: truncated mid-value", "read_rig",
         rig_case_file("mvgnn", "truncated.yaml", text=_third), run_read_rig,
         Raises(ReaderError, YAML_ERROR)),
    Case("calibration mvgnn yaml: truncated mid-camera", "read_rig",
         rig_case_file("mvgnn", "truncated.yaml", text=_half), run_read_rig,
         Raises(ReaderError, r"cameras\['2'\]: missing field 'R'")),
    Case("calibration mvgnn json: malformed (single quotes)", "read_rig",
         rig_case_file("mvgnn", "malformed.json", text=_single_quotes), run_read_rig,
         Raises(ReaderError, JSON_ERROR)),
    Case("calibration mvgnn json: truncated", "read_rig",
         rig_case_file("mvgnn", "truncated.json", text=_half), run_read_rig,
         Raises(ReaderError, JSON_ERROR)),
    Case("calibration voxelpose: malformed (fx not a number)", "read_rig(image_size=)",
         rig_case_file("voxelpose", "voxelpose.json", edit=_voxelpose("fx", "1063.5px"), **VP),
         run_read_rig, Raises(ReaderError, r"camera 1: key 'fx' is not a \(nested\) list of num")),
    Case("calibration voxelpose: truncated", "read_rig(image_size=)",
         rig_case_file("voxelpose", "voxelpose.json", text=_half, **VP), run_read_rig,
         Raises(ReaderError, JSON_ERROR)),
    Case("calibration 4d-association: malformed (RT of 11 values)", "read_rig",
         rig_case_file("4d_association", "calibration.json", edit=_four_d("RT", lambda v: v[:11])),
         run_read_rig, Raises(ReaderError, r"camera '2': key 'RT' has 11 values, expected 12")),
    Case("calibration 4d-association: truncated", "read_rig",
         rig_case_file("4d_association", "calibration.json", text=_half), run_read_rig,
         Raises(ReaderError, JSON_ERROR)),
    Case("calibration panoptic: malformed (K 2x2)", "read_rig",
         rig_case_file("panoptic", "calibration_panoptic.json", edit=_panoptic_K_2x2),
         run_read_rig, Raises(ReaderError, r"camera 00_12: key 'K' has 4 values, expected 9")),
    Case("calibration panoptic: truncated", "read_rig",
         rig_case_file("panoptic", "calibration_panoptic.json", text=_half), run_read_rig,
         Raises(ReaderError, JSON_ERROR)),
    Case("calibration: not a known format", "read_rig",
         rig_case_file("mvgnn", "other.json", text=lambda t: '{"intrinsics": [1, 2, 3]}'),
         run_read_rig, Raises(ReaderError, r"not a known rig format: expected the mvgnn schema")),
    Case("calibration: missing file", "read_rig_or_shipped",
         lambda folder: {"file": folder / "rig.yaml"}, lambda m: read_rig_or_shipped(m["file"]),
         Raises(ReaderError, r"cannot be read \(No such file or directory\)")),
    Case("calibration: misspelt shipped rig name", "read_rig_or_shipped",
         lambda folder: {}, lambda m: read_rig_or_shipped("shelff"),
         Raises(ReaderError, r"shelff: neither a shipped rig \(campus, shelf\) nor a calibration")),
    # --- calibration files: missing a camera ----------------------------------------------
    Case("calibration: missing a camera the detections use", "load_user_frames",
         detections_case(rig_edit=_drop_camera), run_load_user_frames,
         Raises(ReaderError, r"view '4' is not a camera of .*rig\.yaml; its cameras are \['0', "
                             r"'1', '2', '3'\]")),
    Case("calibration panoptic: missing a requested camera", "read_rig",
         rig_case_file("panoptic", "calibration_panoptic.json", edit=_panoptic_drop),
         run_read_rig, Raises(ReaderError, r"no camera\(s\) \['00_12'\] in the file")),
    Case("calibration voxelpose: no image size for a camera", "read_rig(image_size={...})",
         rig_case_file("voxelpose", "voxelpose.json", image_size={"0": SHELF_SIZE}),
         run_read_rig, Raises(ReaderError, r"no image size given for camera\(s\) \['1', '2'")),
    Case("calibration voxelpose: no image size at all (user entry point)", "load_user_frames",
         lambda folder: detections_case()(folder) | {"rig": rig_path("shelf"),
                                                     "named": rig_path("shelf")},
         run_load_user_frames,
         Raises(ReaderError, r"has no image size; give it: rig_image_size=\[W,H\] "
                             r"\(mvgnn-infer, mvgnn-bench\)")),
    # --- calibration files: bad values ----------------------------------------------------
    Case("calibration: non-rotation R (scaled by 2)", "read_rig",
         rig_case_file("mvgnn", "rig.yaml", edit=_scale_R(2.0)), run_read_rig,
         Raises(ReaderError, r"cameras\['1'\]: field 'R' is not a rotation .*expected an "
                             r"orthonormal matrix, det \+1")),
    Case("calibration: reflection R (det -1)", "read_rig",
         rig_case_file("mvgnn", "rig.yaml", edit=_scale_R(-1.0)), run_read_rig,
         Raises(ReaderError, r"field 'R' is not a rotation \(.*det = -1\.0000\)")),
    Case("calibration 4d-association: non-rotation R", "read_rig",
         rig_case_file("4d_association", "calibration.json",
                       edit=_four_d("RT", lambda v: [3.0, *v[1:]])),
         run_read_rig, Raises(ReaderError, r"camera '2': field 'R' is not a rotation")),
    Case("calibration: NaN focal length", "read_rig",
         rig_case_file("mvgnn", "rig.yaml", edit=_set_K(0, 0, math.nan)), run_read_rig,
         Raises(ReaderError, r"cameras\['1'\]: field 'K' has a NaN or infinite value")),
    Case("calibration voxelpose: NaN focal length", "read_rig(image_size=)",
         rig_case_file("voxelpose", "voxelpose.json", edit=_voxelpose("fx", math.nan), **VP),
         run_read_rig, Raises(ReaderError, r"camera 1: key 'fx' has a NaN or infinite value")),
    Case("calibration: zero focal length", "read_rig",
         rig_case_file("mvgnn", "rig.yaml", edit=_set_K(1, 1, 0.0)), run_read_rig,
         Raises(ReaderError, r"field 'K' has a focal length <= 0, expected fx, fy > 0")),
    Case("calibration voxelpose: zero focal length", "read_rig(image_size=)",
         rig_case_file("voxelpose", "voxelpose.json", edit=_voxelpose("fy", 0.0), **VP),
         run_read_rig, Raises(ReaderError, r"camera 1: field 'K' has a focal length <= 0")),
    Case("calibration: transposed K", "read_rig",
         rig_case_file("mvgnn", "rig.yaml", edit=_transpose_K), run_read_rig,
         Raises(ReaderError, r"cameras\['1'\]: field 'K' has the rows .* expected \[\[fx, s, cx\]"
                             r", \[0, fy, cy\], \[0, 0, 1\]\] \(a transposed K\?\)")),
    Case("calibration 4d-association: zero image size", "read_rig",
         rig_case_file("4d_association", "calibration.json",
                       edit=_four_d("imgSize", lambda v: [0, v[1]])),
         run_read_rig, Raises(ReaderError, r"camera '2': field 'image_size' is \[0\.0, 776\.0\], "
                                           r"expected the positive \(width, height\)")),
    Case("calibration: fractional image size", "read_rig",
         rig_case_file("mvgnn", "rig.yaml",
                       edit=lambda d: d["cameras"][1].__setitem__("image_size", [1032.5, 776])),
         run_read_rig, Raises(ReaderError, r"field 'image_size' is \[1032\.5, 776\.0\], "
                                           r"expected whole pixels")),
    Case("calibration: both t and center", "read_rig",
         rig_case_file("mvgnn", "rig.yaml", edit=_add_centre), run_read_rig,
         Raises(ReaderError, r"cameras\['1'\]: both 't' and 'center' given, expected one")),
    Case("calibration: repeated camera names", "read_rig",
         rig_case_file("mvgnn", "rig.yaml", edit=_repeat_name), run_read_rig,
         Raises(ReaderError, r"camera name\(s\) \['1'\] repeat, expected unique names")),
    Case("calibration: misspelt optional field (distortion for dist)", "read_rig",
         rig_case_file("mvgnn", "rig.yaml", edit=_rename_field("dist", "distortion")),
         run_read_rig,
         Fallback(r"cameras\['1'\]: unknown field\(s\) \['distortion'\] ignored; the camera "
                  r"fields are", check_unknown_field_ignored,
                  "the unknown field is ignored (here: no distortion), with a warning")),
    # --- detections -----------------------------------------------------------------------
    Case("detections: malformed JSON", "load_user_frames",
         detections_case(text=lambda t: t.replace('"views"', "views", 1)), run_load_user_frames,
         Raises(ReaderError, JSON_ERROR)),
    Case("detections: truncated", "load_user_frames",
         detections_case(text=_half), run_load_user_frames, Raises(ReaderError, JSON_ERROR)),
    Case("detections: NaN coordinate", "load_user_frames",
         detections_case(_set_value(0, "1", 0, math.nan)), run_load_user_frames,
         Raises(ReaderError, r"frames\[0\]\['1'\]\[\d+\]\[\d+\] \(\w+\): a NaN or infinite value, "
                             r"expected finite numbers")),
    Case("detections: infinite coordinate", "load_user_frames",
         detections_case(_set_value(1, "2", 1, math.inf)), run_load_user_frames,
         Raises(ReaderError, r"frames\[1\]\['2'\]\[\d+\]\[\d+\] \(\w+\): a NaN or infinite")),
    Case("detections: negative score", "load_user_frames",
         detections_case(_set_value(0, "1", 2, -0.2)), run_load_user_frames,
         Raises(ReaderError, r"score -0\.2, expected in \[0, 1\] \(0 = not detected")),
    Case("detections: score far above 1", "load_user_frames",
         detections_case(_set_value(0, "1", 2, 2.0)), run_load_user_frames,
         Raises(ReaderError, r"score 2, expected in \[0, 1\]")),
    Case("detections: score slightly above 1 (OpenPose's 1.02)", "read_detections",
         make_score_102, run_read_detections,
         Fallback(None, check_score_clamped, "read as 1 (documented: up to 1.05 is clamped)")),
    Case("detections: joints outside the image", "load_user_frames",
         detections_case(_outside_image), run_load_user_frames,
         Fallback(r"2 detected joint\(s\) lie outside their camera's image and were dropped "
                  r"\(first: frame 0, view '1'", check_outside_dropped,
                  "the joints are dropped (scored 0), one warning says how many")),
    Case("detections: wrong joint count for the declared skeleton", "load_user_frames",
         detections_case(_extra_joint), run_load_user_frames,
         Raises(ReaderError, r"frames\[0\]\['1'\]\[0\]: 16 joints, expected 15 \(canonical15\)")),
    Case("detections: declared coco17, people of 15 joints", "load_user_frames",
         detections_case(_declare("coco17")), run_load_user_frames,
         Raises(ReaderError, r"frames\[0\]\['0'\]\[0\]: 15 joints, expected 17 \(coco17\)")),
    Case("detections: unknown skeleton", "load_user_frames",
         detections_case(_declare("smpl24")), run_load_user_frames,
         Raises(ReaderError, r"'skeleton': \"smpl24\" is not known, expected one of coco17")),
    Case("detections openpose: COCO-18 people (54 values)", "read_detections",
         openpose_case(values_per_person=54), run_read_detections,
         Fallback(None, check_coco18, "read as OpenPose's COCO-18 model (coco18)")),
    Case("detections openpose: 20 joints a person (60 values)", "read_detections",
         openpose_case(values_per_person=60), run_read_detections,
         Raises(ReaderError, r"people of 60 values, which is no skeleton known here \(51 coco17, "
                             r"54 coco18, 75 body25")),
    Case("detections openpose: a frame missing in one view", "load_user_frames",
         openpose_case(drop=("1", 1)), run_load_openpose,
         Fallback(r"camera '1': no file for frames 1 \(1 of 3\); those frames have the other "
                  r"views", check_frame_without_view,
                  "frames are matched by number: that frame has the other views, one warning")),
    Case("detections openpose: a truncated frame file (mvgnn-infer)", "mvgnn.infer.infer",
         make_infer_truncated_file, run_infer,
         Fallback(r"not valid JSON.*; that view is left out of the frame", check_infer_went_on,
                  "that view is left out of that frame with a warning naming the file; the "
                  "other frames and views run and poses.json is written")),
    Case("detections: a frame leaves one view out", "load_user_frames",
         detections_case(_leave_out_view), run_load_user_frames,
         Fallback(None, check_view_left_out,
                  "the view has no detections in that frame (documented: 'left out' = [])")),
    Case("detections: one view only", "load_user_frames",
         detections_case(_one_view), run_load_user_frames,
         Raises(ReaderError, r"1 view\(s\) \['0'\], expected at least 2 cameras to triangulate")),
    Case("detections: normalised coordinates, not pixels", "load_user_frames",
         detections_case(_normalise), run_load_user_frames,
         Raises(ReaderError, r"all \d+ detected joints have x, y in \[0, 1\]: normalised "
                             r"coordinates\? expected pixels")),
    Case("detections: repeated frame index", "load_user_frames",
         detections_case(_repeat_index), run_load_user_frames,
         Raises(ReaderError, r"frames\[1\]\['index'\]: 0 repeats frames\[0\], expected unique")),
    Case("detections: min_score outside [0, 1]", "load_user_frames(min_score=)",
         lambda folder: detections_case(min_score=-0.1)(folder) | {"named": None},
         run_load_user_frames,
         Raises(ValueError, r"load_user_frames: min_score = -0\.1, expected in \[0, 1\]")),
    Case("detections: negative capture-space size", "load_user_frames(space_size=)",
         lambda folder: detections_case(space_center=[0, 0, 1000], space_size=[8000, -1, 2000])(
             folder) | {"named": None},
         run_load_user_frames,
         Raises(ValueError, r"space_size = \[8000, -1, 2000\], expected 3 positive sizes \(mm\)")),
    # --- configs --------------------------------------------------------------------------
    Case("config: unknown key (mvgnn-infer thresold=0.5)", "hydra compose infer",
         config_case("infer", *INFER, "thresold=0.5"), run_compose,
         Raises(ConfigCompositionException, r"Could not override 'thresold'")),
    Case("config: unknown model key (model.serach.eps)", "hydra compose train",
         config_case("train", "model=crg", "model.serach.eps=10"), run_compose,
         Raises(ConfigCompositionException, r"Could not override 'model\.serach\.eps'")),
    Case("config: unknown constructor key (+model.hiden_channels)",
         "hydra compose train + instantiate", config_case("train", "model=crg",
                                                          "+model.hiden_channels=3"),
         run_instantiate_model,
         Raises(InstantiationException, r"unexpected keyword argument 'hiden_channels'")),
    Case("config: unknown search key (+model.search.epsilon)",
         "hydra compose train + instantiate",
         config_case("train", "model=crg", "+model.search.epsilon=3"), run_instantiate_model,
         Raises(InstantiationException, r"unknown model\.search keys \['epsilon'\]")),
    Case("config: eps larger than tau0 (model=crg)", "hydra compose train + instantiate",
         config_case("train", "model=crg", "model.search.eps=300"), run_instantiate_model,
         Raises(InstantiationException,
                r"model\.search\.eps: 300(\.0)? mm is larger than "
                r"model\.search\.tau0 \(200\.0 mm\)")),
    Case("config: eps larger than tau0 (pipeline=epi_crg search.eps=300)", "build_pipeline",
         config_case("infer", *INFER, "pipeline=epi_crg", "threshold=0.5", "prg_checkpoint=null",
                     "search.eps=300"),
         run_pipeline_from_config,
         Raises(ValueError, r"search\.eps: 300 mm is larger than search\.tau0")),
    Case("config: compile not a bool (compile=yes)", "build_pipeline",
         config_case("infer", *INFER, "pipeline=epi_crg", "threshold=0.5", "prg_checkpoint=null",
                     "compile=yes"),
         run_pipeline_from_config,
         Raises(ValueError, r"compile: 'yes' is not true or false")),
    Case("config: zero lattice step (model.search.tau0=0)", "hydra compose train + instantiate",
         config_case("train", "model=crg", "model.search.tau0=0"), run_instantiate_model,
         Raises(InstantiationException, r"model\.search\.tau0: 0, expected > 0 mm")),
    Case("config: negative NMS distance (model=crg)", "hydra compose train + instantiate",
         config_case("train", "model=crg", "model.search.nms_distance=-5"),
         run_instantiate_model,
         Raises(InstantiationException, r"model\.search\.nms_distance: -5, expected >= 0")),
    Case("config: negative search score threshold (model=crg)",
         "hydra compose train + instantiate",
         config_case("train", "model=crg", "model.search.score_threshold=-0.5"),
         run_instantiate_model,
         Raises(InstantiationException,
                r"model\.search\.score_threshold: -0\.5, expected in \[0, 1\]")),
    Case("config: negative pair-seed gap (model.search.pair_seed_gap=-1)",
         "hydra compose train + instantiate",
         config_case("train", "model=crg", "model.search.pair_seed_gap=-1"),
         run_instantiate_model,
         Raises(InstantiationException, r"model\.search\.pair_seed_gap: -1, expected >= 0 mm")),
    Case("config: seed refinement not a bool (model.search.pair_seed_refine=maybe)",
         "hydra compose train",
         config_case("train", "model=crg", "model.search.pair_seed_refine=maybe"),
         run_compose,  # the typed search settings refuse it as it is composed
         Raises(ConfigCompositionException,
                r"Error merging override model\.search\.pair_seed_refine=maybe")),
    Case("config: negative weighted-mean radius (model.search.mean_radius=-100)",
         "hydra compose train + instantiate",
         config_case("train", "model=crg", "model.search.mean_radius=-100"),
         run_instantiate_model,
         Raises(InstantiationException, r"model\.search\.mean_radius: -100, expected >= 0 mm")),
    Case("config: body offset at the origin (model=crg_fused)",
         "hydra compose train + instantiate",
         config_case("train", "model=crg_fused", "model.body_offsets_mm=[[0,0,0]]"),
         run_instantiate_model,
         Raises(InstantiationException, r"body_offsets_mm must be finite .* none of them the")),
    Case("config: every training query a seed (model=crg_fused_seeds model.seed_fraction=1)",
         "hydra compose train + instantiate",
         config_case("train", "model=crg_fused_seeds", "model.seed_fraction=1"),
         run_instantiate_model,
         Raises(InstantiationException, r"need seed_fraction in \[0, 1\).* got 1, ")),
    Case("config: an unknown learning-rate schedule (model=prg model.lr_schedule=linear)",
         "hydra compose train + instantiate",
         config_case("train", "model=prg", "model.lr_schedule=linear"), run_instantiate_model,
         Raises(InstantiationException, r"PRGModule: lr_schedule 'linear' is not one of")),
    Case("config: zero training queries (model=crg)", "hydra compose train + instantiate",
         config_case("train", "model=crg", "model.queries_per_frame=0"), run_instantiate_model,
         Raises(InstantiationException, r"need queries_per_frame >= 1 .* got 0")),
    Case("config: MMG threshold above 1", "hydra compose train + instantiate",
         config_case("train", "model=mmg", "model.threshold=1.5"), run_instantiate_model,
         Raises(InstantiationException, r"model\.threshold: 1\.5 is outside \[0, 1\]")),
    Case("config: negative clustering threshold (threshold=-0.1)", "build_pipeline",
         config_case("infer", *INFER, "matcher=epipolar", "threshold=-0.1"),
         run_pipeline_from_config,
         Raises(ValueError, r"threshold: -0\.1 is not in \[0, 1\] \(or auto / null\)")),
    Case("config: unknown pipeline setting", "build_pipeline",
         settings_case(matcher="epipolar", thresold=0.5), run_build_pipeline,
         Raises(ValueError, r"pipeline: unknown keys \['thresold'\]; known: \['matcher'")),
    Case("config: unknown estimator setting (estimator.sigma=3)", "build_pipeline",
         settings_case(matcher="epipolar", threshold=0.5,
                       estimator={"name": "triangulation", "sigma": 3}),
         run_build_pipeline,
         Raises(ValueError, r"initial_estimator: triangulation: .*unexpected keyword .*sigma")),
    Case("config: negative scene count (data.train_size=-1)", "hydra compose train + instantiate",
         config_case("train", "data=synthetic_shelf", "data.train_size=-1"),
         run_instantiate_data,
         Raises(InstantiationException, r"train_size -1, expected a whole number of scenes")),
    Case("config: negative pictures (mvgnn-infer pictures=-1)", "mvgnn.infer.infer",
         config_case("infer", "rig=shelf", "detections=x.json", "pictures=-1"),
         run_infer_config,
         Raises(ValueError, r"pictures: -1 frames to draw; expected >= 0")),
    Case("config: negative NMS distance override (pipeline search.nms_distance=-5)",
         "build_pipeline",
         settings_case(matcher="epipolar", threshold=0.5, refiner_checkpoint="shipped",
                       estimator=None, search={"nms_distance": -5}),
         run_build_pipeline, Raises(ValueError, r"search\.nms_distance: -5, expected >= 0"),),
    Case("config: person threshold outside [0, 1] (person_threshold=-1)", "build_pipeline",
         settings_case(matcher="epipolar", threshold=0.5, prg_checkpoint="shipped",
                       person_threshold=-1),
         run_build_pipeline, Raises(ValueError, r"person_threshold: -1"),),
    # --- view counts ----------------------------------------------------------------------
    Case("views: a one-view frame into the pipeline", "PosePipeline",
         frame_case([2], matcher="epipolar", threshold=0.5), run_pipeline_on_frame,
         Raises(ValueError, r"needs at least two views \(cameras\); the frame has 1")),
    Case("views: MLP-Baseline built for 5 views on a 3-view frame", "PosePipeline",
         frame_case([0, 1, 3], matcher="epipolar", threshold=0.5, refiner="mlp_baseline",
                    refiner_checkpoint="shipped", estimator=None),
         run_pipeline_on_frame,
         Raises(ValueError, r"built for 5 views, got 3; an MLP over concatenated views cannot")),
    Case("views: synthetic data on one camera (data.cameras=[0])",
         "hydra compose train + instantiate",
         config_case("train", "data=synthetic_shelf", "data.cameras=[0]"), run_instantiate_data,
         Raises(InstantiationException,
                r"min_views = 2, expected 2\.\.1 \(the rig has 1 cameras\)")),
    Case("views: camera index out of range (data.cameras=[0,9])",
         "hydra compose train + instantiate",
         config_case("train", "data=synthetic_shelf", "data.cameras=[0,9]"),
         run_instantiate_data,
         Raises(InstantiationException, r"rig has no camera 9; it has 5 \(indices 0\.\.4")),
    Case("views: MLP-Baseline for fewer than 2 views (model.net.num_views=1)",
         "hydra compose train + instantiate",
         config_case("train", "model=mlp_baseline", "model.net.num_views=1"), run_instantiate_model,
         Raises(InstantiationException, r"num_views"),),
    # --- outputs: nothing half-written ----------------------------------------------------
    Case("output: write_rig_yaml of an unreadable rig keeps the old file", "write_rig_yaml",
         make_existing_rig_file, run_write_rig_yaml,
         Raises(ValueError, r"cameras\['2'\]: field 't' has a NaN or infinite value; nothing "
                            r"written", after=after_old_file_kept)),
    Case("output: write_rig_yaml into a missing folder", "write_rig_yaml",
         make_rig_into_missing_folder, run_write_rig_yaml,
         Raises(FileNotFoundError, r"cannot be written, folder .*missing does not exist",
                after=after_nothing_created)),
    Case("output: write_detections that fails leaves no temporary file", "write_detections",
         make_detections_over_folder, run_write_detections,
         Raises(IsADirectoryError, r"Is a directory", after=after_no_temporary_file)),
    Case("output: mvgnn-infer on detections of a camera the rig lacks writes nothing",
         "mvgnn.infer.infer", make_infer_bad_detections, run_infer,
         Raises(ReaderError, r"view '7' is not a camera of .*rig\.yaml; its cameras are",
                after=after_no_output)),
]  # fmt: skip


def run_case(case: Case, folder: Path):
    """Build the case's input in ``folder`` and check the entry point's outcome."""
    made = case.make(folder)
    expect = case.expect
    if isinstance(expect, Raises):
        with pytest.raises(expect.error, match=expect.match) as info:
            case.run(made)
        named = made.get("named", made.get("file"))
        if named is not None:
            assert str(named) in str(info.value), f"the message does not name {named}"
        if expect.after is not None:
            expect.after(made)
        return
    if expect.warning is None:
        result = case.run(made)  # filterwarnings=error: any warning fails the test
    else:
        with pytest.warns(UserWarning, match=expect.warning) as record:
            result = case.run(made)
        assert len(record) == 1, [str(w.message) for w in record]
        named = made.get("named", made.get("file"))
        if named is not None:
            assert str(named) in str(record[0].message), f"the warning does not name {named}"
    expect.check(result, made)


def _param(case: Case):
    marks = [pytest.mark.xfail(reason=case.not_fixed, strict=True)] if case.not_fixed else []
    return pytest.param(case, id=case.name, marks=marks)


def test_case_names_are_unique():
    names = [case.name for case in CASES]
    assert len(set(names)) == len(names), sorted(n for n in names if names.count(n) > 1)


@pytest.mark.parametrize("case", [_param(case) for case in CASES])
def test_bad_input(case: Case, tmp_path: Path):
    run_case(case, tmp_path)


def test_the_valid_inputs_pass(tmp_path: Path):
    """Every case corrupts a valid input: the valid ones go through (else a case could pass
    on an unrelated error)."""
    from mvgnn.data.user_frames import load_user_frames

    for fmt, name, kwargs in [("mvgnn", "rig.yaml", {}), ("mvgnn", "rig.json", {}),
                              ("voxelpose", "vp.json", VP), ("4d_association", "4d.json", {}),
                              ("panoptic", "panoptic.json", {})]:  # fmt: skip
        rig = run_read_rig(rig_case_file(fmt, name, **kwargs)(tmp_path))
        torch.testing.assert_close(rig.cameras.R, _rig().cameras.R)
        torch.testing.assert_close(rig.cameras.t, _rig().cameras.t, rtol=1e-6, atol=1e-3)
    for sub in ("detections", "openpose"):
        (tmp_path / sub).mkdir()
    made = detections_case()(tmp_path / "detections")
    frames = load_user_frames(made["rig"], made["file"])
    assert len(frames) == 2 and all(f.num_views == 5 for f in frames)
    assert len(run_load_openpose(openpose_case()(tmp_path / "openpose"))) == 3
