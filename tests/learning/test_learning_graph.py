"""Sequence graphs: local, fully connected, global (folding, tails, merging)."""

import itertools

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from learning.demonstration import Demonstration
from learning.errors import GraphError, LearningTypeError
from learning.graph import fold_walk, full_graph, global_graph, local_graph


def node_of(g, label):
    nodes = g.nodes_of(label)
    assert len(nodes) == 1, (label, g.nodes)
    return nodes[0]


def test_repetition_with_incomplete_tail_folds_into_two_node_cycle():
    g = global_graph([list("ABABAC")])
    assert sorted(g.nodes) == ["A", "B", "C"]
    a, b, c = node_of(g, "A"), node_of(g, "B"), node_of(g, "C")
    assert g.successors(a) == sorted([b, c])  # the cycle is left from its middle (the tail A)
    assert g.successors(b) == [a]
    assert g.accepts("ABABABAC") and g.accepts("AC")
    assert not g.accepts("ABC")


def test_fold_walk_merges_later_repetitions_into_first_run():
    assert fold_walk(list("XABCABCABY")) == [0, 1, 2, 3, 1, 2, 3, 1, 2, 9]


def test_folding_prefers_the_longest_repetition():
    # "ABAC ABAC": length 4 first, so the two A's inside a run stay distinct nodes
    g = global_graph([list("ABACABAC")])
    assert g.n_nodes == 4
    assert len(g.nodes_of("A")) == 2


def test_fold_false_keeps_the_chain():
    g = global_graph([list("ABABAC")], fold=False)
    assert g.n_nodes == 6


def test_mp_in_two_states_gets_two_global_nodes_and_one_local_node():
    demos = [list("ABAC")]
    g, loc = global_graph(demos), local_graph(demos)
    assert len(g.nodes_of("A")) == 2
    assert len(loc.nodes_of("A")) == 1
    # the local graph accepts an undemonstrated sequence that the global graph rejects
    assert loc.accepts("AC") and not g.accepts("AC")
    assert loc.accepts("ABABAC") and not g.accepts("ABABAC")


def test_merging_branches_at_latest_possible_node_and_never_rejoins():
    g = global_graph([list("ABCD"), list("ABED")])
    b = node_of(g, "B")
    assert sorted(g.nodes[j] for j in g.successors(b)) == ["C", "E"]
    assert len(g.nodes_of("A")) == 1  # the common prefix is shared
    assert len(g.nodes_of("D")) == 2  # the branches are not joined again
    assert not g.accepts("ABCDE")
    assert sorted(map(g.label_path, g.unique_paths())) == [list("ABCD"), list("ABED")]


def test_merging_different_starts_gives_two_initial_nodes():
    g = global_graph([list("AB"), list("CB")])
    assert sorted(g.nodes[i] for i in g.initial_nodes()) == ["A", "C"]


def test_merging_identical_demonstrations_adds_no_nodes():
    g = global_graph([list("ABABC"), list("ABABABC")])
    assert g.n_nodes == 3


def test_unique_paths_of_a_cycle_stop_at_visited_nodes():
    g = global_graph([list("RGRGRB")])
    paths = sorted(map(g.label_path, g.unique_paths()))
    assert paths == [list("RB"), list("RG")]


def test_transitions_record_transition_points():
    d = Demonstration(np.arange(6.0), {"x": np.zeros(6)}, [1, 1, 2, 2, 1, 3])
    g = global_graph([d, d])
    assert g.accepts([1, 2, 1, 3])
    tps = sorted(tp for tps in g.edges.values() for tp in tps)
    assert tps == [(0, 2), (0, 4), (0, 5), (1, 2), (1, 4), (1, 5)]
    loc = local_graph([d])
    assert loc.transition_points(node_of(loc, 1), node_of(loc, 2)) == [(0, 2)]


def test_transition_matrix_has_self_transitions_and_edges():
    g = local_graph([[1, 2, 3]])
    T = g.transition_matrix()
    np.testing.assert_array_equal(T, [[1, 1, 0], [0, 1, 1], [0, 0, 1]])


def test_full_graph_allows_every_transition():
    g = full_graph([1, 2, 3], [[1, 2]])
    assert g.transition_matrix().all()
    assert g.accepts([1, 3, 2, 1])
    assert g.transition_points(0, 1) == [(0, None)]
    assert g.transition_points(0, 2) == []


def test_to_dot_lists_nodes_and_edges():
    dot = global_graph([list("ABAC")]).to_dot()
    assert dot.startswith('digraph "sequence_graph"')
    assert dot.count("->") == 3 and '"2: A"' in dot


def test_graph_dict_roundtrip():
    g = global_graph([[1, 2, 3, 2, 3, 4], [1, 2, 4]])
    h = type(g).from_dict(g.to_dict())
    assert h.nodes == g.nodes and h.edges == g.edges and h.walks == g.walks
    assert h.initial_nodes() == g.initial_nodes()


def test_peeling_like_sequences_fold_into_a_cycle_and_are_accepted():
    d0 = [1, *[2, 3] * 3, 4, *[2, 3] * 2, 4, *[2, 3] * 2, 4, 2, 3, 2]
    d1 = [1, *[2, 3] * 2, 4, *[2, 3] * 2, 4, *[2, 3] * 3, 2, 5]
    g = global_graph([d0, d1])
    assert g.accepts(d0) and g.accepts(d1)
    two, three = node_of(g, 2), node_of(g, 3)
    assert three in g.successors(two) and two in g.successors(three)
    assert g.n_nodes == 5


def test_cycles_in_different_states_stay_separate():
    # the (2 3) cycles before and after the single 4 are different states of the sequence
    g = global_graph([[1, *[2, 3] * 2, 4, *[2, 3] * 4, 2, 5]])
    assert len(g.nodes_of(2)) == 2 and len(g.nodes_of(3)) == 2


@pytest.mark.parametrize(
    "bad, exc",
    [
        ([], GraphError),
        ("ABC", LearningTypeError),
        ([[]], GraphError),
        ([["A", "A", "B"]], GraphError),
        ([[1, None]], GraphError),
    ],
)
def test_bad_sequences_raise_typed_errors(bad, exc):
    with pytest.raises(exc):
        global_graph(bad)


def test_wrong_number_of_transition_points_is_rejected():
    with pytest.raises(GraphError, match="transition points"):
        local_graph([[1, 2, 3]], transition_points=[[5]])


def _no_repeats(seq):
    return all(a != b for a, b in itertools.pairwise(seq))


sequences = st.lists(
    st.lists(st.integers(0, 3), min_size=1, max_size=14).filter(_no_repeats),
    min_size=1,
    max_size=4,
)


@settings(max_examples=150, deadline=None, derandomize=True, database=None)
@given(sequences)
def test_every_demonstrated_sequence_is_accepted_by_its_graphs(seqs):
    for build in (global_graph, local_graph):
        g = build(seqs)
        for s in seqs:
            assert g.accepts(s)
        for d, (w, s) in enumerate(zip(g.walks, seqs, strict=True)):
            assert [g.nodes[n] for n in w] == s, d


@settings(max_examples=100, deadline=None, derandomize=True, database=None)
@given(sequences)
def test_global_graph_accepts_no_more_than_local_graph(seqs):
    g, loc = global_graph(seqs), local_graph(seqs)
    rng = np.random.default_rng(0)
    for _ in range(20):
        cand = [int(x) for x in rng.integers(0, 4, rng.integers(1, 8))]
        if _no_repeats(cand) and g.accepts(cand):
            assert loc.accepts(cand)
