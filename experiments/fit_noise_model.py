"""Fit the detection noise model to the real Shelf OpenPose detections, and check it.

Data (read in place, see shared/data/README.md): ``shelf/4d_association`` — the 5-view
calibration, the real OpenPose BODY_25 detections of the 301 test frames and their 3D ground
truth (Shelf-14 + mid-hip, mapped to canonical15 with ``shelf14_to_canonical15``). The
detections are mapped to canonical15 candidate by candidate
(:data:`mvgnn.data.noise.BODY25_TO_CANONICAL15_CANDIDATES`).

The fit sees frames 0-149 only: the other frames are test data for later issues. It
measures :func:`mvgnn.data.detection_stats.detection_statistics` on the real evidence, sets each
parameter from the statistic it governs (a first guess in closed form), then corrects the
parameters by simulation: synthetic evidence is drawn from the *same* ground-truth poses
through the *same* rig, measured the same way, and each parameter is moved by the gap
between the real and the synthetic value of its statistic (a few damped fixed-point
rounds, common random numbers). The report compares real and synthetic statistics side by
side on the held-out frames 150-300 (and, for reference, on the fit frames), like for like.

    python experiments/fit_noise_model.py                # fit, write the asset and the report
    python experiments/fit_noise_model.py --no-write     # only print the tables

Writes ``mvgnn/assets/noise_shelf.yaml`` (the shipped default model) and
``experiments/results/noise_model.md``.
"""

from __future__ import annotations

import argparse
import math
import shlex
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from mvgnn.data.detection_stats import HIGH_SCORE, detection_statistics, triangulation_statistics
from mvgnn.data.frame import Evidence2D
from mvgnn.data.noise import (
    BODY25_TO_CANONICAL15_CANDIDATES,
    DEFAULT_NOISE_MODEL_PATH,
    DetectionNoiseModel,
    canonical15_candidates,
    synthesize_evidence,
)
from mvgnn.data.readers import (
    read_4dassoc_calibration,
    read_4dassoc_detection_views,
    read_skeletons,
)
from mvgnn.geometry import Camera
from mvgnn.paths import require_data
from mvgnn.skeletons import get_mapping, get_skeleton

RESULTS = Path(__file__).resolve().parent / "results"
JOINTS = get_skeleton("canonical15").joints
J = len(JOINTS)
HEAD = JOINTS.index("head_centre")
# 2D Gaussian jitter of std s per axis: the radial error's median is s * sqrt(2 ln 2).
RAYLEIGH_MEDIAN = math.sqrt(2 * math.log(2))
# Median length of a 3D Gaussian offset of std s per axis (chi with 3 degrees): s * 1.538.
CHI3_MEDIAN = 1.538
HEAD_OPTIONS = {"nose": 0, "left_ear": 18, "right_ear": 17}


@dataclass
class ShelfData:
    cameras: Camera
    detections: list  # [V][F] OpenPoseFrame
    poses: list[torch.Tensor]  # per frame [P, 15, 3] mm

    def real(self, frames, head_joint: int | None = None) -> list:
        """``(evidence, poses, cameras)`` of the real detections of ``frames``."""
        return [(self.real_evidence(f, head_joint), self.poses[f], self.cameras) for f in frames]

    def real_evidence(self, frame: int, head_joint: int | None = None) -> Evidence2D:
        keypoints, views, joints = [], [], []
        for v, view in enumerate(self.detections):
            body25 = list(view[frame].joints)
            if head_joint is not None:  # another BODY_25 joint for the head centre
                body25[BODY25_TO_CANONICAL15_CANDIDATES[HEAD]] = body25[head_joint]
            kp, joint = canonical15_candidates(body25)
            keypoints.append(kp)
            joints.append(joint)
            views.append(np.full(len(joint), v))
        kp = torch.from_numpy(np.concatenate(keypoints)).float()
        view_t = torch.from_numpy(np.concatenate(views))
        joint_t = torch.from_numpy(np.concatenate(joints))
        root = joint_t == JOINTS.index("hip_centre")
        return Evidence2D(
            kp, view_t, joint_t, kp[root], view_t[root], len(self.detections), "canonical15"
        )

    def synthetic(self, model, frames, seed: int, repeats: int) -> list:
        rng = np.random.default_rng(seed)
        return [
            (
                synthesize_evidence(self.poses[f], self.cameras, model, rng),
                self.poses[f],
                self.cameras,
            )
            for _ in range(repeats)
            for f in frames
        ]


def load_shelf(root: Path) -> ShelfData:
    rig = read_4dassoc_calibration(root / "calibration.json")
    detections = read_4dassoc_detection_views(root / "detection", rig)
    to_canonical = get_mapping("shelf14_to_canonical15")
    poses = []
    for people in read_skeletons(root / "gt.txt"):
        # gt.txt is Shelf-14 + mid-hip; the mapping takes the 14, its hip centre is the 15th.
        stacked = [to_canonical(p[:14]) for _, p in sorted(people.items())]
        poses.append(
            torch.from_numpy(np.stack(stacked) if stacked else np.zeros((0, J, 3))).float()
        )
    return ShelfData(rig.cameras, detections, poses)


# --- the fit --------------------------------------------------------------------------------


def _beta_concentration(values: np.ndarray, mean: float) -> float:
    var = float(np.var(values))
    return max(mean * (1 - mean) / max(var, 1e-6) - 1.0, 0.5)


def initial_model(stats, real: dict) -> DetectionNoiseModel:
    """Closed-form first guesses, each from the real statistic it governs."""
    true_scores = stats.score[stats.is_true]
    true_joint = stats.cand_joint[stats.is_true]
    true_mean = np.array([true_scores[true_joint == j].mean() for j in range(J)])
    weak = stats.score[~stats.is_true & (stats.score < HIGH_SCORE)]
    weak_mean = float(weak.mean()) if len(weak) else 0.3
    centred = true_scores - true_mean[true_joint] + true_scores.mean()
    depth_lo, depth_hi = np.quantile(stats.depth, [0.02, 0.98])
    return DetectionNoiseModel(
        jitter_px=real["median_px"][:J] / RAYLEIGH_MEDIAN,
        miss_rate=np.clip(real["miss_unoccluded"][:J] - real["person_miss"], 0.0, 0.95),
        person_miss_rate=real["person_miss"],
        false_rate=real["false_low_per_view"][:J],
        true_score_mean=np.clip(true_mean, 0.05, 0.95),
        reference_depth_mm=round(float(np.median(stats.depth)), -2),
        jitter_depth_exponent=real["depth_slope"],
        outlier_rate=0.05,
        outlier_scale=3.0,
        false_near_fraction=real["false_near_share"],
        false_person_rate=real["false_high_per_view"][JOINTS.index("shoulder_centre")],
        false_person_joint_rate=1.0 - real["miss_unoccluded"][J],
        false_person_min_depth_mm=round(float(depth_lo), -2),
        false_person_max_depth_mm=round(float(depth_hi), -2),
        true_score_concentration=_beta_concentration(centred, float(true_scores.mean())),
        false_score_mean=weak_mean,
        false_score_concentration=_beta_concentration(weak, weak_mean),
        occlusion_miss_rate=0.2,
        occlusion_jitter_scale=1.5,
        occlusion_score_scale=1.0,
    )


def _finite(*values) -> bool:
    return all(v is not None and math.isfinite(v) for v in values)


def refine(model, real: dict, syn: dict, damping: float = 1.0) -> DetectionNoiseModel:
    """One fixed-point step: move each parameter by the real-synthetic gap of its statistic."""

    def ratio(key, index=slice(0, J)):
        r, s = np.asarray(real[key])[index], np.asarray(syn[key])[index]
        out = np.where((s > 0) & np.isfinite(r) & np.isfinite(s), r / np.where(s > 0, s, 1), 1.0)
        return out**damping

    def gap(key, index=slice(0, J)):
        r, s = np.asarray(real[key])[index], np.asarray(syn[key])[index]
        return np.where(np.isfinite(r) & np.isfinite(s), r - s, 0.0) * damping

    tail_real = real["q90_px"][J] / real["median_px"][J]
    tail_syn = syn["q90_px"][J] / syn["median_px"][J]
    # The shape of the depth-normalised error (q25 / median: a bias makes it ring-shaped)
    # sets the bias's share of bias + jitter, the median their common scale.
    sigma, bias = np.asarray(model.jitter_px), np.asarray(model.bias_px)
    total = sigma + bias
    share = np.clip(bias / total + 1.5 * gap("shape"), 0.0, 0.95)
    # With a shared offset the per-view terms are set by what the views disagree on (the
    # residual about the candidates' own triangulation), the offset by the triangulated
    # joints' error; otherwise the per-view terms carry the whole 2D error.
    shared = "residual_px" in real and any(model.offset_mm)
    scale = ratio("residual_px") if shared else ratio("median_px")
    changes = {
        "jitter_px": total * (1 - share) * scale,
        "bias_px": total * share * scale,
        "jitter_depth_exponent": model.jitter_depth_exponent + gap("depth_slope", ()),
        "outlier_rate": float(np.clip(model.outlier_rate + 0.15 * (tail_real - tail_syn), 0, 0.5)),
        "miss_rate": np.clip(np.asarray(model.miss_rate) + gap("miss_unoccluded"), 0.0, 0.95),
        "person_miss_rate": float(
            np.clip(model.person_miss_rate + gap("person_miss", ()), 0.0, 0.95)
        ),
        "false_rate": np.asarray(model.false_rate) * ratio("false_low_per_view"),
        "false_person_rate": model.false_person_rate * float(ratio("false_high_per_view", J)),
        "false_near_fraction": float(
            np.clip(model.false_near_fraction + gap("false_near_share", ()), 0.0, 1.0)
        ),
        "true_score_mean": np.clip(
            np.asarray(model.true_score_mean) + gap("true_score"), 0.05, 0.95
        ),
    }
    if shared:
        changes["offset_mm"] = np.asarray(model.offset_mm) * ratio("error_3d_mm")
    if _finite(real["miss_occluded"][J], syn["miss_occluded"][J]):
        changes["occlusion_miss_rate"] = float(
            np.clip(model.occlusion_miss_rate + gap("miss_occluded", J), 0.0, 0.95)
        )
    occ_real = real["median_px_occluded"] / real["median_px_unoccluded"]
    occ_syn = syn["median_px_occluded"] / syn["median_px_unoccluded"]
    if _finite(occ_real, occ_syn):
        changes["occlusion_jitter_scale"] = model.occlusion_jitter_scale * occ_real / occ_syn
    score_real = real["score_occluded"] / real["score_unoccluded"]
    score_syn = syn["score_occluded"] / syn["score_unoccluded"]
    if _finite(score_real, score_syn):
        changes["occlusion_score_scale"] = float(
            np.clip(model.occlusion_score_scale * score_real / score_syn, 0.05, 1.0)
        )
    return model.replace(**changes)


def error_shape(stats, model: DetectionNoiseModel) -> np.ndarray:
    """Per joint ``[J]``: q25 / median of the detected joints' errors, each divided by the
    model's depth scaling (so that a pure bias gives a narrow distribution at any depth)."""
    matched = stats.error < stats.match_px
    scale = (stats.depth / model.reference_depth_mm) ** model.jitter_depth_exponent
    normalised = stats.error / scale
    out = np.full(J, np.nan)
    for j in range(J):
        e = normalised[matched & (stats.joint == j)]
        if len(e) > 20:
            out[j] = np.quantile(e, 0.25) / np.median(e)
    return out


def fit(
    data: ShelfData,
    frames,
    rounds: int,
    repeats: int,
    seed: int,
    log=print,
    shared_offset: bool = True,
):
    """The fitted model and the real statistics of ``frames``; ``shared_offset=False``:
    every error independent per view (``offset_mm`` 0), the earlier fit."""
    real_stats = detection_statistics(data.real(frames))
    real = real_stats.summary()
    model = initial_model(real_stats, real)
    if shared_offset:
        real |= triangulation_statistics(data.real(frames))
        # First guess: the real triangulated joints' error is all offset, and the per-view
        # terms carry only the residual's share of the 2D error.
        residual_share = np.clip(real["residual_px"][:J] / real["median_px"][:J], 0.2, 1.0)
        model = model.replace(
            offset_mm=np.nan_to_num(real["error_3d_mm"][:J], nan=30.0) / CHI3_MEDIAN,
            jitter_px=np.asarray(model.jitter_px) * residual_share,
        )
    for r in range(rounds):
        samples = data.synthetic(model, frames, seed, repeats)
        syn_stats = detection_statistics(samples)
        syn = syn_stats.summary()
        if shared_offset:
            syn |= triangulation_statistics(samples)
        real["shape"] = error_shape(real_stats, model)
        syn["shape"] = error_shape(syn_stats, model)
        log(
            f"  round {r}: median {syn['median_px'][J]:.2f} / {real['median_px'][J]:.2f} px, "
            f"miss {syn['miss'][J]:.3f} / {real['miss'][J]:.3f}, false per view "
            f"{syn['false_per_view'][J]:.2f} / {real['false_per_view'][J]:.2f}"
            + (
                f", residual {syn['residual_px'][J]:.2f} / {real['residual_px'][J]:.2f} px, "
                f"3D {syn['error_3d_mm'][J]:.1f} / {real['error_3d_mm'][J]:.1f} mm"
                if shared_offset
                else ""
            )
            + " (synthetic / real)"
        )
        model = refine(model, real, syn, damping=0.8)
    return model, real


def rounded(model: DetectionNoiseModel, note: str) -> DetectionNoiseModel:
    """Three significant digits: the shipped file stays readable."""

    def r(x):
        return float(f"{x:.3g}")

    changes = {}
    for key, value in model.to_dict().items():
        if isinstance(value, list):
            changes[key] = [r(v) for v in value]
        elif isinstance(value, float):
            changes[key] = r(value)
    return model.replace(**changes, fitted_on=note)


# --- the report -------------------------------------------------------------------------------


def _fmt(x, digits=1) -> str:
    return "-" if x is None or not math.isfinite(x) else f"{x:.{digits}f}"


def _pair(real, syn, digits=1) -> str:
    return f"{_fmt(real, digits)} / {_fmt(syn, digits)}"


def comparison_table(real: dict, syn: dict) -> str:
    """Markdown: one row per joint (and pooled), real / synthetic in each cell."""
    head = (
        "| joint | n | median px | q25 px | q90 px | missed | missed, occluded | "
        "false / view | true score | false score |\n"
        "| --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: |\n"
    )
    rows = []
    for j, name in enumerate(real["joints"]):
        rows.append(
            f"| {name} | {int(real['n'][j])} | "
            f"{_pair(real['median_px'][j], syn['median_px'][j])} | "
            f"{_pair(real['q25_px'][j], syn['q25_px'][j])} | "
            f"{_pair(real['q90_px'][j], syn['q90_px'][j])} | "
            f"{_pair(real['miss'][j], syn['miss'][j], 3)} | "
            f"{_pair(real['miss_occluded'][j], syn['miss_occluded'][j], 2)} | "
            f"{_pair(real['false_per_view'][j], syn['false_per_view'][j], 2)} | "
            f"{_pair(real['true_score'][j], syn['true_score'][j], 2)} | "
            f"{_pair(real['false_score'][j], syn['false_score'][j], 2)} |"
        )
    return head + "\n".join(rows) + "\n"


def pooled_table(real: dict, syn: dict) -> str:
    edges = real["depth_bins_mm"]
    rows = [
        (
            f"median px at depth {edges[i] / 1000:g}-{edges[i + 1] / 1000:g} m "
            f"(n real {int(real['n_by_depth'][i])})",
            real["median_px_by_depth"][i],
            syn["median_px_by_depth"][i],
            1,
        )
        for i in range(len(edges) - 1)
    ]
    if "residual_px" in real and "residual_px" in syn:
        rows += [
            (
                "triangulated joints (>= 3 views): residual px",
                real["residual_px"][J],
                syn["residual_px"][J],
                1,
            ),
            (
                "triangulated joints (>= 3 views): 3D error mm",
                real["error_3d_mm"][J],
                syn["error_3d_mm"][J],
                1,
            ),
        ]
    rows += [
        ("slope of log error against log depth", real["depth_slope"], syn["depth_slope"], 2),
        ("occluded share of the joints", real["occluded"][J], syn["occluded"][J], 3),
        ("missed, unoccluded", real["miss_unoccluded"][J], syn["miss_unoccluded"][J], 3),
        (
            "people missed in a view (>= 80 % of their joints)",
            real["person_miss"],
            syn["person_miss"],
            3,
        ),
        ("missed, occluded", real["miss_occluded"][J], syn["miss_occluded"][J], 3),
        ("median px, occluded", real["median_px_occluded"], syn["median_px_occluded"], 1),
        ("median px, unoccluded", real["median_px_unoccluded"], syn["median_px_unoccluded"], 1),
        ("nearest score, occluded", real["score_occluded"], syn["score_occluded"], 2),
        ("nearest score, unoccluded", real["score_unoccluded"], syn["score_unoccluded"], 2),
        (
            f"false / view, score >= {HIGH_SCORE}",
            real["false_high_per_view"][J],
            syn["false_high_per_view"][J],
            2,
        ),
        (
            f"false / view, score < {HIGH_SCORE}",
            real["false_low_per_view"][J],
            syn["false_low_per_view"][J],
            2,
        ),
        ("false share of the candidates", real["false_share"][J], syn["false_share"][J], 3),
        (
            "false candidates near a person (any joint type, < 100 px)",
            real["false_near_share"],
            syn["false_near_share"],
            3,
        ),
        ("joints projected outside the image", real["outside_share"], syn["outside_share"], 4),
        (
            "  of those, with a candidate within 50 px",
            real["outside_detected"],
            syn["outside_detected"],
            3,
        ),
    ]
    lines = ["| statistic (pooled) | real | synthetic |", "| --- | ---: | ---: |"]
    lines += [f"| {name} | {_fmt(r, d)} | {_fmt(s, d)} |" for name, r, s, d in rows]
    return "\n".join(lines) + "\n"


def head_choice_table(data: ShelfData, frames) -> str:
    lines = [
        "| BODY_25 joint for head_centre | median px (detected) | missed (no candidate "
        "within 50 px) | median px of all |",
        "| --- | ---: | ---: | ---: |",
    ]
    for name, index in HEAD_OPTIONS.items():
        stats = detection_statistics(data.real(frames, head_joint=index))
        errors = stats.error[stats.joint == HEAD]
        matched = errors[errors < stats.match_px]
        lines.append(
            f"| {name} ({index}) | {np.median(matched):.1f} | "
            f"{(errors >= stats.match_px).mean():.3f} | {np.median(errors):.1f} |"
        )
    return "\n".join(lines) + "\n"


def speed(model, cameras: Camera, people: int = 4, scenes: int = 400) -> float:
    """Scenes of evidence per second, one thread, ``people`` standing in the rig's middle."""
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        rng = np.random.default_rng(0)
        centre = cameras.center.mean(0)
        template = torch.zeros(J, 3)
        template[:, 2] = torch.linspace(1600, 100, J)
        offsets = torch.stack(
            [torch.tensor([math.cos(a), math.sin(a), 0.0]) * 800 for a in range(people)]
        )
        poses = template + offsets[:, None] + torch.tensor([centre[0], centre[1], 0.0])
        synthesize_evidence(poses, cameras, model, rng)
        start = time.perf_counter()
        for _ in range(scenes):
            synthesize_evidence(poses, cameras, model, rng)
        return scenes / (time.perf_counter() - start)
    finally:
        torch.set_num_threads(threads)


def _span(text: str) -> range:
    lo, hi = (int(v) for v in text.split(":"))
    return range(lo, hi)


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--data", default=None, help="real-data root (default: MVGNN_DATA)")
    parser.add_argument("--fit-frames", type=_span, default=range(0, 150), help="lo:hi")
    parser.add_argument("--heldout-frames", type=_span, default=range(150, 301), help="lo:hi")
    parser.add_argument("--rounds", type=int, default=10)
    parser.add_argument("--repeats", type=int, default=3, help="synthetic draws per frame")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--model-out", type=Path, default=DEFAULT_NOISE_MODEL_PATH)
    parser.add_argument("--report", type=Path, default=RESULTS / "noise_model.md")
    parser.add_argument("--no-write", action="store_true", help="print only")
    parser.add_argument(
        "--per-view-only",
        action="store_true",
        help="no shared 3D offset: every error independent per view (the earlier fit)",
    )
    args = parser.parse_args(argv)
    passed = sys.argv[1:] if argv is None else argv
    command = " ".join(["python experiments/fit_noise_model.py", *map(shlex.quote, passed)])

    fit_frames, heldout = args.fit_frames, args.heldout_frames
    if set(fit_frames) & set(heldout):
        parser.error("the fit frames and the held-out frames overlap")
    data = load_shelf(require_data("shelf/4d_association", args.data))
    print(f"fitting on frames {fit_frames.start}-{fit_frames.stop - 1}")
    model, real_fit = fit(
        data, fit_frames, args.rounds, args.repeats, args.seed, shared_offset=not args.per_view_only
    )
    note = (
        f"Shelf OpenPose BODY_25 detections (shared/data/shelf/4d_association), frames "
        f"{fit_frames.start}-{fit_frames.stop - 1}, by experiments/fit_noise_model.py"
    )
    model = rounded(model, note)

    def measured(samples) -> dict:
        return detection_statistics(samples).summary() | triangulation_statistics(samples)

    syn_fit = measured(data.synthetic(model, fit_frames, args.seed + 1, args.repeats))
    real_fit |= triangulation_statistics(data.real(fit_frames))
    real_held = measured(data.real(heldout))
    syn_held = measured(data.synthetic(model, heldout, args.seed + 2, args.repeats))
    rate = speed(model, data.cameras)

    held_name = f"frames {heldout.start}-{heldout.stop - 1}"
    fit_name = f"frames {fit_frames.start}-{fit_frames.stop - 1}"
    med_r, med_s = real_held["median_px"][J], syn_held["median_px"][J]
    report = "\n".join(
        [
            "# Detection noise model: real Shelf OpenPose vs synthetic evidence",
            "",
            f"Made by `{command}` ({time.strftime('%Y-%m-%d')}).",
            "",
            "Real: the OpenPose BODY_25 detections of Shelf (`shelf/4d_association`), mapped to "
            "canonical15 candidate by candidate (`BODY25_TO_CANONICAL15_CANDIDATES` = "
            f"{BODY25_TO_CANONICAL15_CANDIDATES}). Synthetic: `synthesize_evidence` with the "
            "fitted model, from the same ground-truth poses through the same 5 cameras "
            f"({args.repeats} draws per frame), measured the same way "
            "(`detection_statistics`, 50 px match radius). Cells read real / synthetic. The "
            f"model was fitted on {fit_name} only; {held_name} are held out.",
            "",
            "A false candidate is one farther than 50 px from every projected ground-truth "
            "joint of its type, so people the ground truth leaves out count as false: "
            "false-candidate counts depend on the scene (how many unannotated people "
            "stand in it), not only on the detector. Occlusion is rare in the fit frames "
            "(about 1 % of the joints), so its parameters are weakly determined.",
            "",
            f"## Held out: {held_name}",
            "",
            f"Pooled median nearest-candidate error: real {med_r:.1f} px, synthetic "
            f"{med_s:.1f} px ({100 * (med_s - med_r) / med_r:+.0f} %).",
            "",
            comparison_table(real_held, syn_held),
            pooled_table(real_held, syn_held),
            f"## Fit frames: {fit_name} (in sample, for reference)",
            "",
            comparison_table(real_fit, syn_fit),
            pooled_table(real_fit, syn_fit),
            f"## The head centre's BODY_25 joint ({fit_name})",
            "",
            "Shelf's ground-truth head centre (midpoint of bottom and top head) against the "
            "candidates of each single BODY_25 joint; the best one is used.",
            "",
            head_choice_table(data, fit_frames),
            "## The fitted parameters (`mvgnn/assets/noise_shelf.yaml`)",
            "",
            "```yaml",
            "\n".join(f"{k}: {v}" for k, v in model.to_dict().items()),
            "```",
            "",
            f"Speed: {rate:.0f} scenes/s of evidence for 5 views x 4 people on one thread "
            "(`torch.set_num_threads(1)`).",
            "",
        ]
    )
    print(report)
    if not args.no_write:
        args.model_out.write_text("")  # fail early on an unwritable path
        model.save(
            args.model_out,
            header=f"Detection noise model fitted to {note}.\nMade by: {command}",
        )
        args.report.parent.mkdir(parents=True, exist_ok=True)
        args.report.write_text(report)
        print(f"wrote {args.model_out} and {args.report}")


if __name__ == "__main__":
    main()
