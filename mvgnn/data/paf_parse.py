"""Person-level parsing of one view's bottom-up OpenPose BODY_25 candidates.

OpenPose's greedy parse (Cao et al., 2017, section 2.4), run on the part-affinity (PAF) scores
that 4D-Association's detection files ship (:data:`~mvgnn.data.readers.BODY25_PAF_PAIRS`):
the limbs are visited along the body tree from the neck outwards (:data:`PARSE_ORDER`); for
each limb the candidate pairs scoring at least ``min_paf`` are taken best first, each
candidate at most once per limb, and joined into people: a pair whose two ends belong to no
one starts a person, a pair with one end in a person adds the other end to it (if that person
has no candidate of that joint yet), a pair joining two people merges them when they share no
joint. People with fewer than ``min_parts`` candidates or a mean score (candidate and
connection scores over the candidate count, as OpenPose) under ``min_mean_score`` are
dropped, their candidates left ungrouped.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from mvgnn.data.readers import BODY25_PAF_PAIRS

__all__ = ["PARSE_ORDER", "PafParse", "openpose_frames", "parse_view", "parsed_people"]

NUM_BODY25 = 25

#: The BODY_25 limbs in the order the parse connects them (OpenPose's BODY_25 part pairs:
#: the trunk and the limbs from the neck outwards, then the head, then the two redundant
#: shoulder-ear links, then the feet).
PARSE_ORDER: tuple[tuple[int, int], ...] = (
    (1, 8), (1, 2), (1, 5), (2, 3), (3, 4), (5, 6), (6, 7), (8, 9), (9, 10), (10, 11),
    (8, 12), (12, 13), (13, 14), (1, 0), (0, 15), (15, 17), (0, 16), (16, 18), (2, 17),
    (5, 18), (14, 19), (19, 20), (14, 21), (11, 22), (22, 23), (11, 24),
)  # fmt: skip

_PAF_INDEX = {pair: i for i, pair in enumerate(BODY25_PAF_PAIRS)}
if sorted(PARSE_ORDER) != sorted(BODY25_PAF_PAIRS):  # pragma: no cover - a typo guard
    raise AssertionError("PARSE_ORDER must visit each of the 26 BODY_25 PAF limbs once")


@dataclass(frozen=True)
class PafParse:
    """The people of one view.

    Attributes:
        person: 25 arrays ``[n_j]`` int64: the person of each candidate of BODY_25 joint
            ``j`` (its row in the file), ``-1`` where it joined no kept person.
        people: ``[N, 25]`` int64: each person's candidate row per joint, ``-1`` for none.
        scores: ``[N]``: each person's candidate scores plus connection (PAF) scores.
    """

    person: tuple[np.ndarray, ...]
    people: np.ndarray
    scores: np.ndarray

    @property
    def num_people(self) -> int:
        return int(self.people.shape[0])


def _check(joints, pafs) -> tuple[list[np.ndarray], list[np.ndarray]]:
    if len(joints) != NUM_BODY25:
        raise ValueError(f"parse_view: joints has {len(joints)} arrays, expected 25 (BODY_25)")
    if len(pafs) != len(BODY25_PAF_PAIRS):
        raise ValueError(
            f"parse_view: pafs has {len(pafs)} matrices, expected {len(BODY25_PAF_PAIRS)}"
        )
    cands = [
        np.asarray(c, dtype=np.float64).reshape(-1, 3) if np.size(c) else np.zeros((0, 3))
        for c in joints
    ]
    mats = []
    for i, (a, b) in enumerate(BODY25_PAF_PAIRS):
        m = np.asarray(pafs[i], dtype=np.float64)
        want = (len(cands[a]), len(cands[b]))
        if m.size == 0 and 0 in want:
            m = np.zeros(want)
        if m.shape != want:
            raise ValueError(
                f"parse_view: pafs[{i}] (joints {a}-{b}) has shape {m.shape}, expected {want}"
            )
        mats.append(m)
    return cands, mats


def parse_view(
    joints: Sequence[np.ndarray],
    pafs: Sequence[np.ndarray],
    *,
    min_paf: float = 0.05,
    min_parts: int = 3,
    min_mean_score: float = 0.4,
) -> PafParse:
    """Group one view's BODY_25 candidates into people by their PAF scores.

    Args:
        joints: 25 arrays ``[n_j, 3]`` (x px, y px, score), e.g. ``OpenPoseFrame.joints``.
        pafs: the 26 ``[n_a, n_b]`` PAF score matrices of
            :data:`~mvgnn.data.readers.BODY25_PAF_PAIRS` (``OpenPoseFrame.pafs``).
        min_paf: a pair of candidates scoring less is never connected.
        min_parts, min_mean_score: people with fewer candidates, or a lower mean score, are
            dropped (OpenPose's defaults: 3 and 0.4).
    """
    cands, mats = _check(joints, pafs)
    owner = [np.full(len(c), -1, dtype=np.int64) for c in cands]
    people: list[np.ndarray] = []  # per person its candidate row per joint
    scores: list[float] = []
    alive: list[bool] = []
    for a, b in PARSE_ORDER:
        paf = mats[_PAF_INDEX[(a, b)]]
        rows, cols = np.nonzero(paf >= min_paf)
        order = np.argsort(-paf[rows, cols], kind="stable")
        used_a, used_b = set(), set()
        for ia, ib in zip(rows[order].tolist(), cols[order].tolist(), strict=True):
            if ia in used_a or ib in used_b:
                continue
            used_a.add(ia)
            used_b.add(ib)
            link = float(paf[ia, ib])
            pa, pb = int(owner[a][ia]), int(owner[b][ib])
            if pa < 0 and pb < 0:
                row = np.full(NUM_BODY25, -1, dtype=np.int64)
                row[a], row[b] = ia, ib
                owner[a][ia] = owner[b][ib] = len(people)
                people.append(row)
                scores.append(cands[a][ia, 2] + cands[b][ib, 2] + link)
                alive.append(True)
            elif pa >= 0 and pb < 0:
                if people[pa][b] < 0:
                    people[pa][b] = ib
                    owner[b][ib] = pa
                    scores[pa] += cands[b][ib, 2] + link
            elif pa < 0 and pb >= 0:
                if people[pb][a] < 0:
                    people[pb][a] = ia
                    owner[a][ia] = pb
                    scores[pb] += cands[a][ia, 2] + link
            elif pa != pb:
                if ((people[pa] >= 0) & (people[pb] >= 0)).any():
                    continue  # both have a candidate of some joint: two people
                # Merge the later person into the earlier one.
                keep, gone = min(pa, pb), max(pa, pb)
                for j in np.flatnonzero(people[gone] >= 0).tolist():
                    people[keep][j] = people[gone][j]
                    owner[j][people[gone][j]] = keep
                people[gone][:] = -1
                scores[keep] += scores[gone] + link
                alive[gone] = False
            else:
                scores[pa] += link  # a redundant limb inside one person
    kept = []
    for p, row in enumerate(people):
        parts = int((row >= 0).sum())
        if alive[p] and parts >= min_parts and scores[p] / parts >= min_mean_score:
            kept.append(p)
    new_id = np.full(len(people) + 1, -1, dtype=np.int64)  # slot -1 -> -1
    new_id[kept] = np.arange(len(kept))
    person = tuple(new_id[o] for o in owner)
    table = np.stack([people[p] for p in kept]) if kept else np.zeros((0, 25), dtype=np.int64)
    return PafParse(person, table, np.asarray([scores[p] for p in kept], dtype=np.float64))


def parsed_people(joints: Sequence[np.ndarray], parse: PafParse) -> np.ndarray:
    """The people of a parse as OpenPose's ``--write_json`` writes them: ``[N, 25, 3]``
    (x px, y px, score) BODY_25 rows, ``(0, 0, 0)`` for a joint the person lacks."""
    cands = [np.asarray(c, dtype=np.float64).reshape(-1, 3) for c in joints]
    people = np.zeros((parse.num_people, NUM_BODY25, 3))
    for p, row in enumerate(parse.people):
        for j in np.flatnonzero(row >= 0).tolist():
            people[p, j] = cands[j][row[j]]
    return people


def openpose_frames(views, numbers: Sequence[int], names: Sequence[str], *,
                    part_candidates: bool = False, **options):  # fmt: skip
    """Bottom-up BODY_25 candidates with PAF scores (``views[v][f]``:
    :class:`~mvgnn.data.readers.OpenPoseFrame`, e.g. the Shelf files of 4D-Association)
    turned into what OpenPose's ``--write_json`` would write for them: per frame a
    :class:`~mvgnn.data.readers.DetectionFrame` whose people are :func:`parse_view`'s
    (``options``) and, with ``part_candidates``, every candidate as ``--part_candidates``
    adds. ``numbers``: the frames' numbers; ``names``: the views' camera names."""
    from mvgnn.data.readers import DetectionFrame

    for f, number in enumerate(numbers):
        people, candidates = {}, {}
        for name, view in zip(names, views, strict=True):
            frame = view[f]
            joints = [np.asarray(c, dtype=np.float64).reshape(-1, 3) for c in frame.joints]
            people[name] = parsed_people(joints, parse_view(joints, frame.pafs, **options))
            if part_candidates:
                candidates[name] = tuple(joints)
        yield DetectionFrame(int(number), people, (), candidates)
