"""Matching of people across views (MMG edges): precision / recall / F1 of same-person pairs
(:func:`matching_scores`, :class:`MatchingScores`), from edge lists or labels."""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass

import numpy as np

__all__ = [
    "MatchingScores",
    "matching_scores",
    "matching_scores_from_labels",
    "pairs_from_edge_index",
    "same_person_pairs",
]


@dataclass(frozen=True)
class MatchingScores:
    """Counts of same-person pairs; add them over frames. Rates in percent; a rate with an
    empty denominator is 100 (nothing of that kind to get wrong)."""

    true_positives: int
    false_positives: int
    false_negatives: int

    @property
    def precision(self) -> float:
        predicted = self.true_positives + self.false_positives
        return 100.0 * self.true_positives / predicted if predicted else 100.0

    @property
    def recall(self) -> float:
        actual = self.true_positives + self.false_negatives
        return 100.0 * self.true_positives / actual if actual else 100.0

    @property
    def f1(self) -> float:
        p, r = self.precision, self.recall
        return 2 * p * r / (p + r) if p + r else 0.0

    def __add__(self, other: MatchingScores) -> MatchingScores:
        return MatchingScores(
            self.true_positives + other.true_positives,
            self.false_positives + other.false_positives,
            self.false_negatives + other.false_negatives,
        )

    def as_dict(self) -> dict[str, float]:
        return {"precision": self.precision, "recall": self.recall, "F1": self.f1}

    def __str__(self) -> str:
        return (
            f"matching: precision {self.precision:.2f} %, recall {self.recall:.2f} %, "
            f"F1 {self.f1:.2f} % (TP {self.true_positives}, FP {self.false_positives}, "
            f"FN {self.false_negatives})"
        )


def _pair_set(pairs, what: str) -> set[tuple[int, int]]:
    out = set()
    for k, pair in enumerate(pairs):
        i, j = (int(v) for v in pair)
        if i == j:
            raise ValueError(f"{what}: pair {k} joins node {i} to itself")
        out.add((min(i, j), max(i, j)))
    return out


def pairs_from_edge_index(edge_index, keep=None) -> set[tuple[int, int]]:
    """Unordered node pairs ``(i < j)`` of a PyG-style ``edge_index [2, E]``; with ``keep
    [E]`` (bool, e.g. ``probability >= 0.5``) only the kept edges. Both directions of an
    edge give one pair."""
    index = np.asarray(edge_index)
    if index.ndim != 2 or index.shape[0] != 2:
        raise ValueError(f"edge_index: shape {index.shape}, expected [2, E]")
    if keep is not None:
        keep = np.asarray(keep, bool).reshape(-1)
        if keep.shape != (index.shape[1],):
            raise ValueError(f"keep: {keep.size} values for {index.shape[1]} edges")
        index = index[:, keep]
    return _pair_set(index.T, "edge_index")


def same_person_pairs(labels) -> set[tuple[int, int]]:
    """All pairs ``(i < j)`` of nodes with the same cluster label ``labels [N]``; a negative
    label means "no person" and pairs with nothing."""
    labels = np.asarray(labels).reshape(-1)
    out = set()
    for label in np.unique(labels[labels >= 0]):
        members = np.flatnonzero(labels == label)
        out.update((int(a), int(b)) for k, a in enumerate(members) for b in members[k + 1 :])
    return out


def matching_scores(predicted_pairs: Iterable, true_pairs: Iterable) -> MatchingScores:
    """Precision / recall / F1 of predicted same-person pairs against the true ones (pairs
    are unordered ``(i, j)`` node indices)."""
    predicted = _pair_set(predicted_pairs, "predicted pairs")
    actual = _pair_set(true_pairs, "true pairs")
    tp = len(predicted & actual)
    return MatchingScores(tp, len(predicted) - tp, len(actual) - tp)


def matching_scores_from_labels(predicted_labels, true_labels) -> MatchingScores:
    """:func:`matching_scores` of the same-person pairs of two clusterings ``[N]``."""
    predicted, actual = np.asarray(predicted_labels), np.asarray(true_labels)
    if predicted.shape != actual.shape:
        raise ValueError(f"labels: shapes {predicted.shape} and {actual.shape} differ")
    return matching_scores(same_person_pairs(predicted), same_person_pairs(actual))
