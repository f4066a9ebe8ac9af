"""Sequence graphs (paper §3 "Sequence graphs"): local, fully connected and global.

A :class:`SequenceGraph` is a directed graph whose nodes are each linked to one movement
primitive (MP) label; one MP may be linked to several nodes. Self-transitions always exist
(an MP stays active for many control steps) and are not stored as edges. Every stored
transition ``(i, j)`` carries the transition points (TPs) at which it was observed, as
``(demonstration index, sample index)`` pairs (the sample index is ``None`` when only label
sequences were given).

Input convention
----------------
``sequences`` is a list with one entry per demonstration; an entry is either a sequence of MP
labels (one label per MP *activation*, so two consecutive labels always differ), or a
:class:`~learning.demonstration.Demonstration`, whose label sequence and transition points are
used. ``transition_points`` (optional) gives, per demonstration, the sample indices at which
activation ``k + 1`` starts (``len(labels) - 1`` integers).

Every builder also records the *walk* of every demonstration through the graph: the node of each
activation (``SequenceGraph.walks``). The transition classifiers take their training data from
these walks.

Readings chosen where the paper is not exact
--------------------------------------------
* **Folding** (Algorithm 1) is run on the demonstration's walk, a list with one node id per
  activation. A *repetition* at ``(s, l)`` is two adjacent runs ``walk[s:s+l]`` and
  ``walk[s+l:s+2l]`` with equal MP labels that are not already the same nodes. Lengths are
  searched longest first (``l = floor(m/2) .. 1``), starts left to right. Folding merges the
  ``k``-th node of the second run into the ``k``-th node of the first (the earlier node
  survives), so the transition that entered the second run now enters the first run's first
  node: a cycle. Then the **tail** is merged: the activations after the second run that continue
  the run's pattern (further complete repetitions and a final incomplete prefix of the run) are
  merged into the cycle's nodes, so the cycle can be left from its middle. Because the walk keeps
  every activation, "merged nodes are removed" holds for the graph (a node is an equivalence
  class of activations) while the walk still tells which node each activation belongs to.
* **Unique paths**: maximal simple paths from an *initial node* — a node at which a
  demonstration started. (The paper says "a node without inputs"; after folding, the first node
  can lie on a cycle and have inputs, so the recorded start nodes are used.) A path ends at a
  node with no outputs or whose outputs all go to nodes already on the path. Successors are
  visited in increasing node index, so the order is deterministic.
* **Merging** (Algorithm 2): for each unique path of the new graph (in order), the path of the
  combined graph with the longest equal prefix is found. Two nodes at position ``k`` of the two
  paths are equal when they link the same MP and their input transition on the path is the same
  (i.e. the nodes before them were found equal; at ``k = 0`` both are initial nodes). The prefix
  nodes are merged; the remaining nodes of the path become a new branch, which is never joined
  to existing nodes later. Nodes of the new graph already placed by an earlier path keep their
  place. Finally every transition of the new graph (including cycle-closing ones that no unique
  path contains) is added through the node mapping, so every demonstration remains a walk of the
  combined graph.
* **Fully connected graph**: one node per MP and every transition allowed, as the paper's
  baseline. Its classifiers see every MP's features (see :mod:`learning.transitions`).
"""

from __future__ import annotations

import itertools
from collections.abc import Hashable, Iterable, Sequence
from dataclasses import dataclass, field

import numpy as np

from .errors import GraphError, LearningTypeError

__all__ = [
    "SequenceGraph",
    "fold_walk",
    "full_graph",
    "global_graph",
    "local_graph",
    "merge_graphs",
]

TransitionPoint = tuple[int, int | None]

_MAX_PATHS = 100_000


# --------------------------------------------------------------------------- the graph


@dataclass
class SequenceGraph:
    """A directed graph of MP nodes with transition points.

    Parameters
    ----------
    nodes : list of hashable
        ``nodes[i]`` is the MP label of node ``i``.
    edges : dict (int, int) -> list of (int, int or None)
        Transition ``i -> j`` (``i != j``) and the TPs ``(demonstration, sample)`` at which it
        was observed (may be empty for allowed but unobserved transitions).
    initial : list of int
        Nodes at which a demonstration started (or may start).
    walks : list of list of int
        Per demonstration, the node of every activation.
    kind : str
        ``"local"``, ``"global"``, ``"full"`` or ``"custom"``.
    """

    nodes: list[Hashable]
    edges: dict[tuple[int, int], list[TransitionPoint]] = field(default_factory=dict)
    initial: list[int] = field(default_factory=list)
    walks: list[list[int]] = field(default_factory=list)
    kind: str = "custom"

    def __post_init__(self) -> None:
        m = len(self.nodes)
        for i, j in self.edges:
            if not (0 <= i < m and 0 <= j < m):
                raise GraphError(f"edge ({i}, {j}) refers to a node outside 0..{m - 1}")
            if i == j:
                raise GraphError(f"edge ({i}, {i}): self-transitions are implicit, do not store")
        for i in self.initial:
            if not 0 <= i < m:
                raise GraphError(f"initial node {i} outside 0..{m - 1}")
        self.initial = sorted(set(int(i) for i in self.initial))
        self._succ = [[] for _ in range(m)]
        self._pred = [[] for _ in range(m)]
        for i, j in sorted(self.edges):
            self._succ[i].append(j)
            self._pred[j].append(i)

    # ------------------------------------------------------------------ queries

    @property
    def n_nodes(self) -> int:
        """Number of nodes ``m``."""
        return len(self.nodes)

    def successors(self, i: int) -> list[int]:
        """Nodes reachable from node ``i`` by one transition, excluding ``i`` itself (sorted)."""
        self._check_node(i)
        return list(self._succ[i])

    def predecessors(self, i: int) -> list[int]:
        """Nodes with a transition into node ``i``, excluding ``i`` itself (sorted)."""
        self._check_node(i)
        return list(self._pred[i])

    def initial_nodes(self) -> list[int]:
        """Nodes at which a demonstration started (sorted)."""
        return list(self.initial)

    def nodes_of(self, label: Hashable) -> list[int]:
        """All nodes linked to MP ``label``."""
        return [i for i, lab in enumerate(self.nodes) if lab == label]

    def labels(self) -> list[Hashable]:
        """The distinct MP labels, in order of their first node."""
        seen: dict = {}
        for lab in self.nodes:
            seen.setdefault(lab, None)
        return list(seen)

    def transition_points(self, i: int, j: int) -> list[TransitionPoint]:
        """TPs of the transition ``i -> j`` (empty list if it exists but was never observed)."""
        if (i, j) not in self.edges:
            raise GraphError(f"there is no transition {i} -> {j}")
        return list(self.edges[(i, j)])

    def transition_matrix(self) -> np.ndarray:
        """The m x m transition matrix (1 = transition allowed; the diagonal is always 1).

        Returns
        -------
        ndarray of int8, shape (n_nodes, n_nodes)
        """
        m = self.n_nodes
        T = np.eye(m, dtype=np.int8)
        for i, j in self.edges:
            T[i, j] = 1
        return T

    def unique_paths(self) -> list[list[int]]:
        """Maximal simple paths from the initial nodes (see module docstring).

        Returns
        -------
        list of list of int
            Node sequences, in depth-first order with successors by increasing index.
        """
        paths: list[list[int]] = []
        for start in self.initial:
            stack = [[start]]
            while stack:
                path = stack.pop()
                ext = [j for j in self._succ[path[-1]] if j not in path]
                if not ext:
                    paths.append(path)
                    if len(paths) > _MAX_PATHS:
                        raise GraphError(f"more than {_MAX_PATHS} unique paths")
                    continue
                for j in reversed(ext):
                    stack.append([*path, j])
        return paths

    def label_path(self, path: Iterable[int]) -> list[Hashable]:
        """MP labels along a node path."""
        return [self.nodes[i] for i in path]

    def accepts(self, sequence: Sequence[Hashable]) -> bool:
        """Whether the label sequence is a walk of the graph starting at an initial node.

        Self-transitions are allowed, so a repeated label may stay on the same node. The walk
        need not end at a node without outputs.
        """
        seq = list(sequence)
        if not seq:
            return False
        cur = {i for i in self.initial if self.nodes[i] == seq[0]}
        for lab in seq[1:]:
            nxt = set()
            for i in cur:
                if self.nodes[i] == lab:
                    nxt.add(i)
                nxt.update(j for j in self._succ[i] if self.nodes[j] == lab)
            cur = nxt
            if not cur:
                return False
        return bool(cur)

    def to_dot(self, name: str = "sequence_graph") -> str:
        """Graphviz source: one node per graph node (``index: MP``), edges with TP counts."""
        lines = [f'digraph "{name}" {{', "  rankdir=LR;"]
        for i, lab in enumerate(self.nodes):
            shape = "doublecircle" if i in self.initial else "circle"
            lines.append(f'  n{i} [label="{i}: {_dot_escape(lab)}", shape={shape}];')
        for (i, j), tps in sorted(self.edges.items()):
            lines.append(f'  n{i} -> n{j} [label="{len(tps)}"];')
        lines.append("}")
        return "\n".join(lines) + "\n"

    # ------------------------------------------------------------------ (de)serialisation

    def to_dict(self) -> dict:
        """JSON-ready description (labels must be ``int`` or ``str``)."""
        return {
            "kind": self.kind,
            "nodes": [_json_label(x) for x in self.nodes],
            "initial": list(self.initial),
            "edges": [
                [int(i), int(j), [[int(d), None if s is None else int(s)] for d, s in tps]]
                for (i, j), tps in sorted(self.edges.items())
            ],
            "walks": [list(map(int, w)) for w in self.walks],
        }

    @classmethod
    def from_dict(cls, d: dict) -> SequenceGraph:
        """Inverse of :meth:`to_dict`."""
        try:
            edges = {
                (int(i), int(j)): [(int(a), None if b is None else int(b)) for a, b in tps]
                for i, j, tps in d["edges"]
            }
            return cls(
                nodes=list(d["nodes"]),
                edges=edges,
                initial=[int(i) for i in d["initial"]],
                walks=[[int(x) for x in w] for w in d["walks"]],
                kind=str(d["kind"]),
            )
        except (KeyError, TypeError, ValueError) as exc:
            raise GraphError(f"malformed sequence-graph description: {exc}") from exc

    def _check_node(self, i: int) -> None:
        if not 0 <= i < len(self.nodes):
            raise GraphError(f"node {i} outside 0..{len(self.nodes) - 1}")


def _dot_escape(x) -> str:
    return str(x).replace("\\", "\\\\").replace('"', '\\"')


def _json_label(x):
    if isinstance(x, bool) or not isinstance(x, int | str | np.integer):
        raise GraphError(f"MP label {x!r} must be int or str to be serialised")
    return int(x) if isinstance(x, int | np.integer) else x


# --------------------------------------------------------------------------- input parsing


def _parse_sequences(sequences, transition_points=None) -> tuple[list[list], list[list]]:
    """Normalise to (label lists, TP lists) with validation."""
    if isinstance(sequences, str | bytes) or not isinstance(sequences, Sequence):
        raise LearningTypeError(
            "sequences must be a list with one entry per demonstration, got "
            f"{type(sequences).__name__}"
        )
    if len(sequences) == 0:
        raise GraphError("sequences is empty; at least one demonstration is needed")
    if transition_points is not None and len(transition_points) != len(sequences):
        raise GraphError(
            f"transition_points has {len(transition_points)} entries, sequences {len(sequences)}"
        )
    labels_out, tps_out = [], []
    for d, seq in enumerate(sequences):
        if hasattr(seq, "label_sequence") and hasattr(seq, "transition_points"):
            labs = list(seq.label_sequence())
            tps = [int(x) for x in seq.transition_points()]
        else:
            if isinstance(seq, str | bytes) or not isinstance(seq, Sequence | np.ndarray):
                raise LearningTypeError(
                    f"sequences[{d}] must be a sequence of MP labels or a Demonstration, got "
                    f"{type(seq).__name__}"
                )
            labs = [x.item() if isinstance(x, np.generic) else x for x in seq]
            tps = None
        if len(labs) == 0:
            raise GraphError(f"sequences[{d}] is empty")
        for k, lab in enumerate(labs):
            if not isinstance(lab, Hashable) or lab is None:
                raise GraphError(f"sequences[{d}][{k}] = {lab!r} is not a valid MP label")
        for k in range(len(labs) - 1):
            if labs[k] == labs[k + 1]:
                raise GraphError(
                    f"sequences[{d}] has the same MP {labs[k]!r} at activations {k} and {k + 1}; "
                    "give one label per activation (consecutive labels must differ)"
                )
        if transition_points is not None:
            tps = [int(x) for x in transition_points[d]]
        if tps is None:
            tps = [None] * (len(labs) - 1)
        if len(tps) != len(labs) - 1:
            raise GraphError(
                f"sequences[{d}] has {len(labs)} activations but {len(tps)} transition points "
                f"(expected {len(labs) - 1})"
            )
        labels_out.append(labs)
        tps_out.append(tps)
    return labels_out, tps_out


def _edges_from_walks(walks, tps) -> dict[tuple[int, int], list[TransitionPoint]]:
    edges: dict[tuple[int, int], list[TransitionPoint]] = {}
    for d, (w, tp) in enumerate(zip(walks, tps, strict=True)):
        for k in range(len(w) - 1):
            i, j = w[k], w[k + 1]
            if i != j:
                edges.setdefault((i, j), []).append((d, tp[k]))
    return edges


# --------------------------------------------------------------------------- local / full


def local_graph(sequences, transition_points=None) -> SequenceGraph:
    """Local sequence graph: one node per MP, one transition per observed consecutive pair.

    History is ignored, so the graph may contain paths that were never demonstrated.

    Parameters
    ----------
    sequences : list of (sequence of labels or Demonstration)
        One entry per demonstration (see module docstring).
    transition_points : list of sequence of int, optional
        Per demonstration, the start sample of activations ``1 .. n-1``.

    Returns
    -------
    SequenceGraph
        ``kind == "local"``; nodes in order of first appearance.
    """
    labs, tps = _parse_sequences(sequences, transition_points)
    index: dict = {}
    for seq in labs:
        for lab in seq:
            index.setdefault(lab, len(index))
    walks = [[index[x] for x in seq] for seq in labs]
    return SequenceGraph(
        nodes=list(index),
        edges=_edges_from_walks(walks, tps),
        initial=[w[0] for w in walks],
        walks=walks,
        kind="local",
    )


def full_graph(labels, sequences=None, transition_points=None) -> SequenceGraph:
    """The paper's fully connected baseline: one node per MP, every transition allowed.

    Parameters
    ----------
    labels : sequence of hashable
        The MP library's labels (node ``i`` links ``labels[i]``).
    sequences : list, optional
        Demonstrations; if given, their TPs are recorded on the transitions, their walks are
        recorded, and the initial nodes are the demonstrated starts (otherwise every node).
    transition_points : list of sequence of int, optional

    Returns
    -------
    SequenceGraph
        ``kind == "full"``.
    """
    labels = [x.item() if isinstance(x, np.generic) else x for x in labels]
    if len(labels) == 0:
        raise GraphError("labels is empty")
    if len(set(labels)) != len(labels):
        raise GraphError(f"labels contains duplicates: {labels!r}")
    index = {lab: i for i, lab in enumerate(labels)}
    m = len(labels)
    edges: dict[tuple[int, int], list[TransitionPoint]] = {
        (i, j): [] for i in range(m) for j in range(m) if i != j
    }
    walks: list[list[int]] = []
    initial = list(range(m))
    if sequences is not None:
        labs, tps = _parse_sequences(sequences, transition_points)
        for d, seq in enumerate(labs):
            for x in seq:
                if x not in index:
                    raise GraphError(f"sequences[{d}] uses MP {x!r} not in labels")
        walks = [[index[x] for x in seq] for seq in labs]
        for key, v in _edges_from_walks(walks, tps).items():
            edges[key].extend(v)
        initial = [w[0] for w in walks]
    return SequenceGraph(nodes=labels, edges=edges, initial=initial, walks=walks, kind="full")


# --------------------------------------------------------------------------- global: folding


class _UnionFind:
    def __init__(self, n: int) -> None:
        self.parent = list(range(n))

    def find(self, a: int) -> int:
        while self.parent[a] != a:
            self.parent[a] = self.parent[self.parent[a]]
            a = self.parent[a]
        return a

    def union(self, a: int, b: int) -> None:
        """Merge the classes of a and b; the smaller (earlier) representative survives."""
        ra, rb = self.find(a), self.find(b)
        if ra != rb:
            lo, hi = min(ra, rb), max(ra, rb)
            self.parent[hi] = lo


def fold_walk(labels: Sequence[Hashable]) -> list[int]:
    """Folding (the paper's Algorithm 1) of one demonstration's chain.

    Parameters
    ----------
    labels : sequence of hashable, length m
        MP label of each activation (consecutive labels differ).

    Returns
    -------
    walk : list of int, length m
        ``walk[k]`` is the node of activation ``k``; node ids are activation indices of the
        surviving (earliest) activation of each merged class, so ``walk[0] == 0``.

    Notes
    -----
    See the module docstring for the reading of repetitions and tails. Each fold merges at
    least two distinct nodes, so the procedure terminates after fewer than ``m`` folds.
    """
    labs = list(labels)
    m = len(labs)
    uf = _UnionFind(m)
    for length in range(m // 2, 0, -1):
        for s in range(0, m - 2 * length + 1):
            walk = [uf.find(k) for k in range(m)]
            first = walk[s : s + length]
            second = walk[s + length : s + 2 * length]
            if first == second:
                continue  # already folded
            if labs[s : s + length] != labs[s + length : s + 2 * length]:
                continue
            for a, b in zip(first, second, strict=True):
                uf.union(a, b)
            # tail: further repetitions and a final incomplete prefix of the run
            p = s + 2 * length
            while p < m and labs[p] == labs[s + (p - s) % length]:
                uf.union(s + (p - s) % length, p)
                p += 1
    return [uf.find(k) for k in range(m)]


def _compact(walks: list[list[int]], labels_per_walk: list[list]) -> tuple[list, list[list[int]]]:
    """Renumber node ids densely in order of first appearance."""
    index: dict[tuple[int, int], int] = {}
    nodes: list = []
    out = []
    for d, (w, labs) in enumerate(zip(walks, labels_per_walk, strict=True)):
        ow = []
        for k, n in enumerate(w):
            key = (d, n)
            if key not in index:
                index[key] = len(nodes)
                nodes.append(labs[k])
            ow.append(index[key])
        out.append(ow)
    return nodes, out


def _chain_graph(labels: list, tps: list, demo: int, fold: bool) -> SequenceGraph:
    walk = fold_walk(labels) if fold else list(range(len(labels)))
    nodes, (w,) = _compact([walk], [labels])
    edges = {
        (i, j): [(demo, s) for _, s in v] for (i, j), v in _edges_from_walks([w], [tps]).items()
    }
    return SequenceGraph(nodes=nodes, edges=edges, initial=[w[0]], walks=[w], kind="global")


# --------------------------------------------------------------------------- global: merging


def merge_graphs(combined: SequenceGraph, new: SequenceGraph) -> SequenceGraph:
    """Merging (the paper's Algorithm 2): add graph ``new`` to graph ``combined``.

    Parameters
    ----------
    combined : SequenceGraph
        The graph of the demonstrations so far.
    new : SequenceGraph
        The (folded) graph of further demonstrations; its demonstration indices in the TPs are
        kept as they are (the caller numbers demonstrations globally).

    Returns
    -------
    SequenceGraph
        A new graph; ``walks`` are ``combined.walks`` followed by ``new.walks`` mapped.
    """
    nodes = list(combined.nodes)
    edges = {k: list(v) for k, v in combined.edges.items()}
    initial = set(combined.initial)
    succ: list[list[int]] = [combined.successors(i) for i in range(combined.n_nodes)]
    mapping: dict[int, int] = {}

    def comb_paths() -> list[list[int]]:
        g = SequenceGraph(nodes=list(nodes), edges=dict(edges), initial=sorted(initial))
        return g.unique_paths()

    def add_edge(i: int, j: int, tps: list) -> None:
        if i == j:
            return
        if (i, j) not in edges:
            edges[(i, j)] = []
            succ[i].append(j)
        edges[(i, j)].extend(tps)

    for path in new.unique_paths():
        best_len, best_q = 0, None
        for q in comb_paths():
            n = 0
            while (
                n < len(path)
                and n < len(q)
                and new.nodes[path[n]] == nodes[q[n]]
                and (n > 0 or q[0] in initial)
            ):
                n += 1
            if n > best_len:
                best_len, best_q = n, q
        # merge the prefix (stopping where an earlier path already placed a node elsewhere)
        k = 0
        while k < best_len:
            u, v = path[k], best_q[k]
            if u in mapping and mapping[u] != v:
                break
            mapping[u] = v
            k += 1
        # remaining nodes: a new branch (never joined later)
        for u in path[k:]:
            if u not in mapping:
                mapping[u] = len(nodes)
                nodes.append(new.nodes[u])
                succ.append([])
        for a, b in itertools.pairwise(path):
            add_edge(mapping[a], mapping[b], [])
        initial.add(mapping[path[0]])
    for i in range(new.n_nodes):
        if i not in mapping:  # unreachable from an initial node; keep it as its own node
            mapping[i] = len(nodes)
            nodes.append(new.nodes[i])
            succ.append([])
    for (i, j), tps in new.edges.items():
        add_edge(mapping[i], mapping[j], tps)
    initial.update(mapping[i] for i in new.initial)
    walks = [list(w) for w in combined.walks] + [[mapping[n] for n in w] for w in new.walks]
    return SequenceGraph(
        nodes=nodes, edges=edges, initial=sorted(initial), walks=walks, kind="global"
    )


def global_graph(sequences, transition_points=None, fold: bool = True) -> SequenceGraph:
    """Global sequence graph (paper §3): chains → folding → merging.

    Parameters
    ----------
    sequences : list of (sequence of labels or Demonstration)
        One entry per demonstration.
    transition_points : list of sequence of int, optional
    fold : bool, default True
        Fold repetitions (a skill with a fixed number of repetitions can skip folding).

    Returns
    -------
    SequenceGraph
        ``kind == "global"``. Every demonstrated label sequence is accepted.
    """
    labs, tps = _parse_sequences(sequences, transition_points)
    graph = _chain_graph(labs[0], tps[0], 0, fold)
    for d in range(1, len(labs)):
        graph = merge_graphs(graph, _chain_graph(labs[d], tps[d], d, fold))
    return graph
