"""EPFL LASA kinesthetic data: carrot grating (chain, goals, classifiers) and zucchini
peeling (folding, tails, merging)."""

import itertools

import numpy as np
import pytest

from learning.datasets import (
    load_carrot_grating,
    load_peeling_label_sequences,
    load_zucchini_peeling,
)
from learning.demonstration import MPLibrary
from learning.goals import goal_mean_end_points, learn_goals
from learning.graph import global_graph, local_graph
from learning.skill import Skill

pytestmark = pytest.mark.external


@pytest.fixture(scope="module")
def carrot(epfl):
    return load_carrot_grating(epfl)


@pytest.fixture(scope="module")
def peeling(epfl):
    return load_zucchini_peeling(epfl)


def switches(labels):
    return [labels[0]] + [b for a, b in itertools.pairwise(labels) if a != b]


def test_carrot_grating_is_a_twelve_demonstration_chain(carrot):
    assert len(carrot) == 12
    assert all(d.label_sequence() == [1, 2, 3] for d in carrot)
    g = global_graph(carrot)
    assert g.nodes == [1, 2, 3]
    assert sorted(g.edges) == [(0, 1), (1, 2)]
    assert all(len(tps) == 12 for tps in g.edges.values())
    assert g.unique_paths() == [[0, 1, 2]]


def test_carrot_grating_goals_for_each_segment(carrot):
    for label in (1, 2, 3):
        segs = [
            d.channel("position")[s.slice] for d in carrot for s in d.segments() if s.label == label
        ]
        goal = learn_goals(segs)
        ends = np.array([s[-1] for s in segs])
        starts = np.array([s[0] for s in segs])
        assert goal.shape == (3,) and np.all(np.isfinite(goal))
        # the goal lies where the segments were heading: nearer their ends than their starts
        assert np.linalg.norm(goal - ends.mean(0)) < np.linalg.norm(goal - starts.mean(0))
        # and within a few centimetres of the end points of this real data
        assert np.abs(goal - goal_mean_end_points(segs)).max() < 0.08
        # every single segment also gets a goal near its own end
        for s in segs:
            assert np.abs(learn_goals([s]) - s[-1]).max() < 0.1


@pytest.mark.parametrize(
    "classifier, check_timing",
    # GMM gets the order right but switches grate -> back prematurely on a held-out
    # demonstration (as in the paper, GMM is below SVM/IVM); its timing is not asserted.
    [("svm", True), ("lr", True), ("ivm", True), ("gmm", False)],
)
def test_carrot_grating_held_out_demonstrations_are_reproduced(carrot, classifier, check_timing):
    lib = MPLibrary.uniform([1, 2, 3], task="position")
    for held in (0, 5, 11):
        train = [d for i, d in enumerate(carrot) if i != held]
        skill = Skill(classifier=classifier, max_samples_per_node=1500).fit(train, lib)
        out = skill.runner().run(skill.observations(carrot[held]))
        assert switches(out) == [1, 2, 3], (classifier, held)
        if not check_timing:
            continue
        # switches near the demonstrated transition points (within 12 % of the demonstration;
        # with goal-distance features only, reach -> grate tends to switch early)
        tps = carrot[held].transition_points()
        got = [i for i in range(1, len(out)) if out[i] != out[i - 1]]
        assert np.abs(np.array(got) - tps).max() < 0.12 * len(out)


def test_peeling_global_graph_folds_repetitions_into_a_cycle(peeling):
    seqs = [d.label_sequence() for d in peeling]
    assert len(seqs[0]) == 45 and len(seqs[1]) == 33
    g = global_graph(peeling)
    assert all(g.accepts(s) for s in seqs)
    two, three = g.nodes_of(2), g.nodes_of(3)
    assert len(two) == 1 and len(three) == 1
    assert three[0] in g.successors(two[0]) and two[0] in g.successors(three[0])
    # the 2-3 cycle is left from its middle: to 4 after 3, and to the end (5) after 2
    assert g.nodes[g.successors(three[0])[-1]] == 4
    assert 5 in [g.nodes[j] for j in g.successors(two[0])]
    assert g.n_nodes == 5


def test_peeling_each_demonstration_folds_and_tails_merge(peeling):
    for d in peeling:
        g = global_graph([d])
        assert g.accepts(d.label_sequence())
        assert g.n_nodes <= 5  # 45 and 33 activations fold into at most one node per MP


def test_peeling_with_the_label_only_demonstrations(peeling, epfl):
    seqs = [d.label_sequence() for d in peeling]
    for lab in load_peeling_label_sequences(epfl):
        seqs.append([int(x) for x in lab[np.r_[True, lab[1:] != lab[:-1]]]])
    g = global_graph(seqs)
    assert all(g.accepts(s) for s in seqs)
    loc = local_graph(seqs)
    assert loc.n_nodes == 5
    # the global graph is never more permissive than the local one on these sequences
    rng = np.random.default_rng(0)
    for _ in range(200):
        cand = [1, *rng.choice([2, 3, 4, 5], size=rng.integers(1, 12))]
        if g.accepts(cand):
            assert loc.accepts(cand)


def test_peeling_skill_fits_on_arm_positions(peeling):
    lib = MPLibrary.uniform([1, 2, 3, 4, 5], task=["arm1_position", "arm2_position"])
    skill = Skill(classifier="lr", max_samples_per_node=2000).fit(peeling, lib)
    assert skill.graph_.n_nodes == 5
    assert all(skill.goals_[k].shape == (6,) for k in range(1, 6))
