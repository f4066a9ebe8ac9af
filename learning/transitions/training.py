"""Training-set selection of the transition classifiers (paper §3).

At node ``n`` the classes are ``n`` itself and its successors; the inputs are only the features
of the MPs involved. Training data (see :func:`node_training_pieces`): for every transition
point (TP) of every outgoing transition, the samples from the previous TP to the next TP of
that demonstration, each labelled with the node active at that sample — the first part is the
node's own activation, the second part the successor's. Classes are *node indices*, so two
successors linked to the same MP stay distinct. :func:`subsample_indices` bounds the training
cost (seeded, class-stratified).
"""

from __future__ import annotations

import numpy as np

from ..errors import LearningValueError

__all__ = ["node_training_pieces", "subsample_indices"]


def node_training_pieces(graph, node: int) -> list[tuple[int, int, int]]:
    """Which activations train the classifier of ``node`` (paper §3).

    For every outgoing transition ``node -> j`` observed at activation ``k`` of demonstration
    ``d`` (``walks[d][k] == node``, ``walks[d][k+1] == j``), activations ``k`` (class ``node``)
    and ``k + 1`` (class ``j``) are used: the samples from the previous to the next TP.

    Parameters
    ----------
    graph : SequenceGraph
    node : int

    Returns
    -------
    list of (demonstration, activation, class node)
        Without duplicates, in order.
    """
    out: list[tuple[int, int, int]] = []
    seen = set()
    for d, w in enumerate(graph.walks):
        for k in range(len(w) - 1):
            if w[k] == node and w[k + 1] != node:
                for piece in ((d, k, node), (d, k + 1, w[k + 1])):
                    if piece not in seen:
                        seen.add(piece)
                        out.append(piece)
    return out


def subsample_indices(y, max_samples: int | None, random_state: int = 0) -> np.ndarray:
    """Seeded, class-stratified subsample of at most ``max_samples`` indices (sorted).

    Every class keeps at least one sample; classes are reduced in proportion to their size.
    ``None`` or a large enough limit returns all indices.
    """
    y = np.asarray(y)
    n = y.size
    if max_samples is None or n <= max_samples:
        return np.arange(n)
    if max_samples < 1:
        raise LearningValueError(f"max_samples must be >= 1, got {max_samples}")
    rng = np.random.default_rng(random_state)
    keep = []
    classes = np.unique(y)
    for c in classes:
        idx = np.flatnonzero(y == c)
        k = max(1, round(max_samples * idx.size / n))
        keep.append(idx if k >= idx.size else rng.choice(idx, size=k, replace=False))
    return np.sort(np.concatenate(keep))
