"""The PNG pictures of mvgnn.viz: valid files, atomic writes, checked input, right places."""

from __future__ import annotations

import os
import subprocess
import sys

import matplotlib.image
import numpy as np
import pytest
import torch

from mvgnn import viz
from mvgnn.data.datamodules import SyntheticDataModule
from mvgnn.data.readers import load_shipped_rig
from mvgnn.geometry import project
from mvgnn.viz.curves import _family, _metrics_file, _read_metrics
from mvgnn.viz.views import _views_figure

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"

# Lightning CSVLogger's layout: one row per logging call, empty cells for the other metrics.
SPARSE_CSV = """epoch,step,train/loss,val/loss,val/MPJPE,lr-Adam
0,9,1.5,,,
0,19,1.2,,,
0,19,,1.3,300.0,
1,29,0.9,,,
1,39,0.7,,,
1,39,,0.8,150.0,
"""


@pytest.fixture(scope="module")
def frame():
    data = SyntheticDataModule("shelf", test_size=1, sampler={"min_people": 2, "max_people": 2})
    return data.dataset("test").frame(0)


def _assert_png(path, min_side: int = 200) -> np.ndarray:
    assert path.read_bytes()[:8] == PNG_SIGNATURE
    image = matplotlib.image.imread(path)
    assert image.ndim == 3 and image.shape[2] in (3, 4)
    assert min(image.shape[:2]) >= min_side
    assert (image[..., :3] < 0.5).any(), "the picture is blank"
    return image


def _only_file(folder):
    """The folder holds exactly the target: no temporary file left beside it."""
    return sorted(p.name for p in folder.iterdir())


def test_person_colours_are_shared_and_cycle():
    assert viz.person_colour(0) == viz.PERSON_COLOURS[0]
    assert viz.person_colour(len(viz.PERSON_COLOURS)) == viz.person_colour(0)
    assert len(set(viz.PERSON_COLOURS)) == len(viz.PERSON_COLOURS)
    assert viz.TRUTH_COLOUR not in viz.PERSON_COLOURS


def test_plot_scene_writes_a_png_with_everything(frame, tmp_path):
    estimates = frame.poses + 20.0
    target = tmp_path / "new" / "folder" / "scene.png"
    written = viz.plot_scene(
        str(target), frame.cameras, estimates, truth=frame.poses, scores=torch.tensor([0.9, 0.4]),
        space_center=frame.space_center, space_size=frame.space_size,
        camera_names=frame.view_names, title="a scene",
    )  # fmt: skip
    assert written == target
    _assert_png(target)
    assert _only_file(target.parent) == ["scene.png"]


def test_plot_scene_skips_nan_joints_and_takes_a_rig(frame, tmp_path):
    estimates = frame.poses.numpy().copy()
    estimates[0, [1, 4]] = np.nan  # a limb with one missing end
    estimates[1] = np.nan  # nobody there at all
    target = viz.plot_scene(tmp_path / "nan.png", load_shipped_rig("shelf"), estimates,
                              scores=[0.5, 0.1])  # fmt: skip
    _assert_png(target)


def test_plot_scene_with_nobody(frame, tmp_path):
    empty = viz.plot_scene(tmp_path / "empty.png", frame.cameras, torch.zeros(0, 15, 3))
    _assert_png(empty)
    bare = viz.plot_scene(tmp_path / "bare.png", None, None, space_center=[0, 0, 1000],
                            space_size=[4000, 4000, 2000])  # fmt: skip
    _assert_png(bare)


@pytest.mark.parametrize("evidence", ["candidates", "heatmap", None])
def test_plot_views_in_every_evidence_mode(frame, tmp_path, evidence):
    target = viz.plot_views(tmp_path / f"{evidence}.png", frame, frame.poses + 30.0,
                              evidence=evidence, max_columns=2, title=str(evidence))  # fmt: skip
    image = _assert_png(target)
    # 5 views in 2 columns: 3 rows of panels, taller than wide.
    assert image.shape[0] > image.shape[1]
    assert _only_file(tmp_path) == [f"{evidence}.png"]


def test_plot_views_without_estimates_or_truth(frame, tmp_path):
    target = viz.plot_views(tmp_path / "bare.png", frame, truth=False, evidence=None)
    _assert_png(target)


def _rgb(colour: str) -> np.ndarray:
    return np.array([int(colour[i : i + 2], 16) for i in (1, 3, 5)], dtype=np.float64)


def _colour_near(pixels: np.ndarray, ax, xy, colour: str, radius: int = 3) -> bool:
    """Whether ``colour`` is drawn within ``radius`` display px of image pixel ``xy``, placing
    the pixel in the panel by hand: x to the right, y down from the top edge."""
    box = ax.get_window_extent()
    (left, right), (bottom, top) = sorted(ax.get_xlim()), sorted(ax.get_ylim())
    col = box.x0 + (xy[0] - left) / (right - left) * box.width
    row = pixels.shape[0] - (box.y1 - (xy[1] - bottom) / (top - bottom) * box.height)
    row, col = round(row), round(col)
    patch = pixels[row - radius : row + radius + 1, col - radius : col + radius + 1, :3]
    return bool((np.abs(patch.astype(np.float64) - _rgb(colour)).sum(-1) < 30).any())


def test_the_reprojected_skeleton_lands_on_its_projected_joints(frame):
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    pose = frame.poses[:1]
    figure = _views_figure(
        frame, pose, "canonical15", truth=False, truth_joints=None, evidence=None,
        max_columns=3, title=None, func="test",
    )  # fmt: skip
    canvas = FigureCanvasAgg(figure)
    canvas.draw()
    pixels = np.asarray(canvas.buffer_rgba())
    joint_px = project(pose[0].double(), frame.cameras)  # [V, J, 2]
    colour = viz.person_colour(0)
    checked = 0
    for v, ax in enumerate(figure.axes[: frame.num_views]):
        width, height = frame.cameras.image_size[v].tolist()
        x, y = joint_px[v].unbind(-1)
        inside = (x > 50) & (x < width - 50) & (y > 50) & (y < height - 50)
        for point in joint_px[v, inside].tolist():
            assert _colour_near(pixels, ax, point, colour)
            checked += 1
        # Upside down (an image y axis pointing up), the joints would be elsewhere.
        for px, py in joint_px[v, inside].tolist():
            mirrored = np.array([px, height - 1 - py])
            if (np.linalg.norm(joint_px[v].numpy() - mirrored, axis=1) > 150).all():
                assert not _colour_near(pixels, ax, mirrored, colour)
    assert checked >= 10, "the test frame's person should be well inside some views"


def _bad_scene(frame, **change):
    arguments = dict(cameras=frame.cameras, poses=frame.poses)
    arguments.update(change)
    return lambda path: viz.plot_scene(path, **arguments)


def _bad_views(frame, **change):
    arguments = dict(poses=frame.poses)
    arguments.update(change)
    return lambda path: viz.plot_views(path, frame, **arguments)


BAD_CALLS = {
    "scene poses shape": (lambda f: _bad_scene(f, poses=f.poses[0]), "poses has shape"),
    "scene joint count": (lambda f: _bad_scene(f, poses=f.poses[:, :14]), "poses has 14 joints"),
    "scene skeleton": (lambda f: _bad_scene(f, joints="nonsense"), "joints 'nonsense'"),
    "scene truth": (lambda f: _bad_scene(f, truth=f.poses, truth_joints="shelf14"), "truth has"),
    "scene scores": (lambda f: _bad_scene(f, scores=[0.5]), "scores has 1 values"),
    "scene half box": (lambda f: _bad_scene(f, space_center=[0, 0, 0]), "space_center and"),
    "scene box size": (
        lambda f: _bad_scene(f, space_center=[0, 0, 0], space_size=[1, 1]),
        "space_size must",
    ),
    "scene names": (lambda f: _bad_scene(f, camera_names=["a"]), "camera_names has 1"),
    "scene cameras": (lambda f: _bad_scene(f, cameras="shelf"), "cameras must be"),
    "views poses": (lambda f: _bad_views(f, poses=torch.zeros(2, 15, 2)), "poses has shape"),
    "views skeleton": (lambda f: _bad_views(f, joints="body25"), "poses has 15 joints"),
    "views truth": (lambda f: _bad_views(f, truth=torch.zeros(1, 3, 3)), "truth has 3 joints"),
    "views evidence": (lambda f: _bad_views(f, evidence="pictures"), "evidence 'pictures'"),
    "views columns": (lambda f: _bad_views(f, max_columns=0), "max_columns must"),
    "views frame": (lambda f: lambda path: viz.plot_views(path, "frame"), "frame must be"),
}


@pytest.mark.parametrize("case", sorted(BAD_CALLS))
def test_bad_input_raises_and_writes_nothing(frame, tmp_path, case):
    make_call, message = BAD_CALLS[case]
    target = tmp_path / "sub" / "picture.png"
    with pytest.raises(ValueError, match=message):
        make_call(frame)(target)
    assert not target.exists() and not target.parent.exists()


def test_a_failed_call_keeps_the_previous_picture(frame, tmp_path):
    target = tmp_path / "picture.png"
    target.write_bytes(b"previous")
    with pytest.raises(ValueError):
        viz.plot_scene(target, frame.cameras, frame.poses, scores=[1.0])
    assert target.read_bytes() == b"previous"


def test_a_failure_while_saving_leaves_no_partial_file(frame, tmp_path, monkeypatch):
    from matplotlib.figure import Figure

    def broken_savefig(self, handle, **kwargs):
        handle.write(PNG_SIGNATURE)  # half a file, then the disk fills up
        raise OSError("no space left on device")

    monkeypatch.setattr(Figure, "savefig", broken_savefig)
    target = tmp_path / "picture.png"
    target.write_bytes(b"previous")
    with pytest.raises(OSError, match="no space"):
        viz.plot_scene(target, frame.cameras, frame.poses)
    assert target.read_bytes() == b"previous"
    assert _only_file(tmp_path) == ["picture.png"]


def test_the_sparse_lightning_csv_is_read_per_metric(tmp_path):
    path = tmp_path / "metrics.csv"
    path.write_text(SPARSE_CSV)
    series = _read_metrics(path, None, "test")
    # lr-Adam holds no value: left out; the empty cells of the others skipped.
    assert list(series) == ["train/loss", "val/loss", "val/MPJPE"]
    assert series["val/loss"] == ([19.0, 39.0], [1.3, 0.8])
    assert series["train/loss"] == ([9.0, 19.0, 29.0, 39.0], [1.5, 1.2, 0.9, 0.7])
    assert {_family(c) for c in ("train/loss", "val/loss", "train/loss_epoch")} == {"loss"}
    assert _family("val/MPJPE") == "MPJPE"


def test_plot_training_curves_from_a_file_and_from_a_folder(tmp_path):
    old = tmp_path / "logs" / "run" / "version_0" / "metrics.csv"
    new = tmp_path / "logs" / "run" / "version_1" / "metrics.csv"
    for path in (old, new):
        path.parent.mkdir(parents=True)
    old.write_text("epoch,step,train/other\n0,1,5.0\n")
    new.write_text(SPARSE_CSV)
    os.utime(old, (1_000_000, 1_000_000))
    assert _metrics_file(tmp_path / "logs", "test") == new

    from_file = viz.plot_training_curves(tmp_path / "file.png", new, title="run")
    _assert_png(from_file)
    from_folder = viz.plot_training_curves(tmp_path / "out" / "folder.png", tmp_path / "logs",
                                             keys=["val/MPJPE"])  # fmt: skip
    _assert_png(from_folder)
    # The folder's newest run has val/MPJPE; the older one does not, so it was not read.
    with pytest.raises(ValueError, match="train/other"):
        viz.plot_training_curves(tmp_path / "x.png", new, keys=["train/other"])


@pytest.mark.parametrize(
    ("content", "keys", "message"),
    [
        (SPARSE_CSV, ["val/PCP"], r"keys \['val/PCP'\] are not columns"),
        ("epoch,train/loss\n0,1.0\n", None, "no 'step' column"),
        ("epoch,step,train/loss\n0,1,\n", None, "no metric values"),
        ("epoch,step,train/loss\n0,1,lots\n", None, "line 2 has a non-numeric cell"),
    ],
)
def test_a_csv_that_cannot_be_plotted_raises(tmp_path, content, keys, message):
    source = tmp_path / "metrics.csv"
    source.write_text(content)
    target = tmp_path / "curves.png"
    with pytest.raises(ValueError, match=message):
        viz.plot_training_curves(target, source, keys=keys)
    assert not target.exists()


def test_a_folder_without_metrics_raises(tmp_path):
    with pytest.raises(ValueError, match=r"holds no metrics\.csv"):
        viz.plot_training_curves(tmp_path / "curves.png", tmp_path)
    with pytest.raises(ValueError, match="is not a file or a folder"):
        viz.plot_training_curves(tmp_path / "curves.png", tmp_path / "missing.csv")


def test_importing_the_module_does_not_import_matplotlib():
    code = "import sys, mvgnn.viz; print('matplotlib' in sys.modules)"
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                            check=True, timeout=60)  # fmt: skip
    assert result.stdout.strip() == "False"


def test_plot_found_draws_both_pictures_of_a_result(frame, tmp_path):
    from types import SimpleNamespace

    found = SimpleNamespace(poses=frame.poses[:2] + 30.0, scores=torch.tensor([0.9, 0.4]),
                            joints=frame.pose_joints)  # fmt: skip
    scene, views = viz.plot_found(tmp_path / "f", frame, found, title="two found")
    assert (scene.name, views.name) == ("f_scene.png", "f_views.png")
    _assert_png(scene)
    _assert_png(views)
    viz.plot_found(tmp_path / "g", frame, found, truth=False, evidence=None)
    assert sorted(p.name for p in tmp_path.iterdir()) == [
        "f_scene.png", "f_views.png", "g_scene.png", "g_views.png",
    ]  # fmt: skip
