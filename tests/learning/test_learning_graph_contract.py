"""learning.graph's contract: errors name what was wrong (anchored messages), the queries,
the Graphviz and dict forms, worked out by hand on small graphs."""

from __future__ import annotations

import numpy as np
import pytest

from learning.errors import GraphError, LearningTypeError
from learning.graph import SequenceGraph, full_graph, global_graph, local_graph


def chain():
    # 0:A -> 1:B -> 2:C, and 0 -> 2; started at 0
    return SequenceGraph(["A", "B", "C"], {(0, 1): [(0, 5)], (1, 2): [(0, 9)], (0, 2): []},
                         [0], [[0, 1, 2]], "custom")


@pytest.mark.parametrize(
    ("call", "exc", "message"),
    [
        (lambda: SequenceGraph(["A"], {(0, 1): []}), GraphError, r"^edge \(0, 1\) refers to a node outside 0\.\.0$"),
        (lambda: SequenceGraph(["A", "B"], {(-1, 1): []}), GraphError, r"^edge \(-1, 1\) refers to a node outside 0\.\.1$"),
        (lambda: SequenceGraph(["A", "B"], {(1, 1): []}), GraphError, r"^edge \(1, 1\): self-transitions are implicit, do not store$"),
        (lambda: SequenceGraph(["A"], {}, [1]), GraphError, r"^initial node 1 outside 0\.\.0$"),
        (lambda: SequenceGraph(["A"], {}, [-1]), GraphError, r"^initial node -1 outside 0\.\.0$"),
        (lambda: chain().successors(3), GraphError, r"^node 3 outside 0\.\.2$"),
        (lambda: chain().predecessors(-1), GraphError, r"^node -1 outside 0\.\.2$"),
        (lambda: chain().transition_points(1, 0), GraphError, r"^there is no transition 1 -> 0$"),
        (lambda: SequenceGraph([1.5]).to_dict(), GraphError, r"^MP label 1\.5 must be int or str to be serialised$"),
        (lambda: SequenceGraph([True]).to_dict(), GraphError, r"^MP label True must be int or str to be serialised$"),
        (lambda: SequenceGraph.from_dict({"nodes": []}), GraphError, r"^malformed sequence-graph description: 'edges'$"),
        (lambda: local_graph("ABC"), LearningTypeError, r"^sequences must be a list with one entry per demonstration, got str$"),
        (lambda: local_graph(5), LearningTypeError, r"^sequences must be a list with one entry per demonstration, got int$"),
        (lambda: local_graph([]), GraphError, r"^sequences is empty; at least one demonstration is needed$"),
        (lambda: local_graph([[0, 1]], [[3], [4]]), GraphError, r"^transition_points has 2 entries, sequences 1$"),
        (lambda: local_graph(["AB"]), LearningTypeError, r"^sequences\[0\] must be a sequence of MP labels or a Demonstration, got str$"),
        (lambda: local_graph([[0], 7]), LearningTypeError, r"^sequences\[1\] must be a sequence of MP labels or a Demonstration, got int$"),
        (lambda: local_graph([[0], []]), GraphError, r"^sequences\[1\] is empty$"),
        (lambda: local_graph([[0, None]]), GraphError, r"^sequences\[0\]\[1\] = None is not a valid MP label$"),
        (lambda: local_graph([[0, [1]]]), GraphError, r"^sequences\[0\]\[1\] = \[1\] is not a valid MP label$"),
        (lambda: local_graph([[0, 1, 1]]), GraphError, r"^sequences\[0\] has the same MP 1 at activations 1 and 2; give one label per activation \(consecutive labels must differ\)$"),
        (lambda: local_graph([[0, 1, 2]], [[5]]), GraphError, r"^sequences\[0\] has 3 activations but 1 transition points \(expected 2\)$"),
        (lambda: full_graph([]), GraphError, r"^labels is empty$"),
        (lambda: full_graph([0, 1, 0]), GraphError, r"^labels contains duplicates: \[0, 1, 0\]$"),
        (lambda: full_graph([0, 1], [[0, 2]]), GraphError, r"^sequences\[0\] uses MP 2 not in labels$"),
    ],
)
def test_errors_name_what_was_wrong(call, exc, message):
    with pytest.raises(exc, match=message):
        call()


def test_queries_by_hand():
    g = chain()
    assert g.n_nodes == 3 and g.kind == "custom"
    assert g.successors(0) == [1, 2] and g.successors(2) == []
    assert g.predecessors(2) == [0, 1] and g.predecessors(0) == []
    assert g.initial_nodes() == [0]
    assert g.transition_points(0, 1) == [(0, 5)] and g.transition_points(0, 2) == []
    assert g.transition_matrix().tolist() == [[1, 1, 1], [0, 1, 1], [0, 0, 1]]
    assert g.transition_matrix().dtype == np.int8
    assert g.unique_paths() == [[0, 1, 2], [0, 2]]
    assert g.label_path([0, 2]) == ["A", "C"]
    # the lists handed out are copies
    g.successors(0).append(9)
    g.initial_nodes().append(9)
    g.transition_points(0, 1).append((9, 9))
    assert g.successors(0) == [1, 2] and g.initial_nodes() == [0] and g.transition_points(0, 1) == [(0, 5)]


def test_initial_nodes_are_sorted_and_unique_ints():
    g = SequenceGraph(["A", "B", "C"], {}, [2, 0, 2, np.int64(1)])
    assert g.initial_nodes() == [0, 1, 2] and all(type(i) is int for i in g.initial)


def test_nodes_of_and_labels_keep_first_order():
    g = SequenceGraph(["B", "A", "B", "C"])
    assert g.nodes_of("B") == [0, 2] and g.nodes_of("Z") == []
    assert g.labels() == ["B", "A", "C"]


def test_accepts_walks_from_initial_nodes_with_self_transitions():
    g = chain()
    assert g.accepts(["A", "B", "C"]) and g.accepts(["A", "C"]) and g.accepts(["A"])
    assert g.accepts(["A", "A", "B", "B", "C"])  # staying on a node
    assert not g.accepts([]) and not g.accepts(["B"])  # B is not initial
    assert not g.accepts(["A", "C", "B"]) and not g.accepts(["A", "Z"])
    assert not g.accepts(["A", "B", "A"])


def test_to_dot_by_hand():
    g = SequenceGraph(['a"b', "c\\d"], {(0, 1): [(0, 1), (1, 2)]}, [0])
    assert g.to_dot("G") == (
        'digraph "G" {\n'
        "  rankdir=LR;\n"
        '  n0 [label="0: a\\"b", shape=doublecircle];\n'
        '  n1 [label="1: c\\\\d", shape=circle];\n'
        '  n0 -> n1 [label="2"];\n'
        "}\n"
    )
    assert g.to_dot().startswith('digraph "sequence_graph" {')


def test_dict_form_by_hand_and_back():
    g = SequenceGraph([np.int64(3), "x"], {(0, 1): [(0, None), (2, 7)]}, [0], [[0, 1]], "local")
    d = g.to_dict()
    assert d == {"kind": "local", "nodes": [3, "x"], "initial": [0],
                 "edges": [[0, 1, [[0, None], [2, 7]]]], "walks": [[0, 1]]}
    assert type(d["nodes"][0]) is int
    back = SequenceGraph.from_dict(d)
    assert (back.nodes, back.edges, back.initial, back.walks, back.kind) == (
        [3, "x"], {(0, 1): [(0, None), (2, 7)]}, [0], [[0, 1]], "local")
    with pytest.raises(GraphError, match=r"^malformed sequence-graph description: "):
        SequenceGraph.from_dict({**d, "initial": ["zero"]})
    with pytest.raises(GraphError, match=r"^malformed sequence-graph description: "):
        SequenceGraph.from_dict({**d, "edges": [[0, 1, 5]]})


def test_local_graph_by_hand():
    g = local_graph([[0, 1, 2], [0, 2, 1]], [[10, 20], [30, 40]])
    assert g.kind == "local" and g.nodes == [0, 1, 2] and g.initial_nodes() == [0]
    assert g.edges == {(0, 1): [(0, 10)], (1, 2): [(0, 20)], (0, 2): [(1, 30)], (2, 1): [(1, 40)]}
    assert g.walks == [[0, 1, 2], [0, 2, 1]]
    g2 = local_graph([["x", "y"]])
    assert g2.edges == {(0, 1): [(0, None)]}


def test_full_graph_by_hand():
    g = full_graph(["a", "b", "c"], [["b", "c"]], [[4]])
    assert g.kind == "full" and g.nodes == ["a", "b", "c"]
    assert g.initial_nodes() == [1]  # the demonstrated start
    assert full_graph(["a", "b"]).initial_nodes() == [0, 1]  # without demonstrations: any
    assert full_graph([np.int64(4), 5]).nodes == [4, 5]
    assert type(full_graph([np.int64(4), 5]).nodes[0]) is int
    assert sorted(g.edges) == [(0, 1), (0, 2), (1, 0), (1, 2), (2, 0), (2, 1)]
    assert g.edges[(1, 2)] == [(0, 4)] and g.edges[(0, 1)] == []
    assert g.walks == [[1, 2]]
    assert full_graph([5]).edges == {} and full_graph([5]).walks == []


def test_global_graph_keeps_states_apart():
    # A B C and D B E: B in two contexts; the global graph never rejoins branches
    g = global_graph([["A", "B", "C"], ["D", "B", "E"]])
    assert g.kind == "global"
    assert sorted(g.labels()) == ["A", "B", "C", "D", "E"]
    assert len(g.nodes_of("B")) == 2
    assert g.accepts(["A", "B", "C"]) and g.accepts(["D", "B", "E"])
    assert not g.accepts(["A", "B", "E"])
    assert local_graph([["A", "B", "C"], ["D", "B", "E"]]).accepts(["A", "B", "E"])
