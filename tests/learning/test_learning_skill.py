"""The learned skill end to end: fit, runner, graph choices."""

import itertools

import numpy as np
import pytest

from learning.demonstration import Demonstration, MovementPrimitive, MPLibrary
from learning.errors import (
    DemonstrationError,
    LearningTypeError,
    LearningValueError,
    NotFittedError,
)
from learning.skill import Skill, SkillRunner
from learning.synthetic import sequence_demonstration
from learning.transitions import ESTIMATORS


def switches(labels):
    return [labels[0]] + [b for a, b in itertools.pairwise(labels) if a != b]


@pytest.mark.parametrize("classifier", ESTIMATORS)
def test_global_skill_reproduces_every_demonstrated_sequence(branching_demos, library, classifier):
    skill = Skill(classifier=classifier, max_samples_per_node=600).fit(branching_demos, library)
    for demo in branching_demos:
        out = skill.runner().run(skill.observations(demo))
        assert switches(out) == demo.label_sequence(), demo.name


def test_local_graph_cannot_tell_the_branches_apart(branching_demos, library):
    # MP 2 and MP 3 are each followed by the other in one of the two sequences; without
    # history the local runner keeps switching between them
    skill = Skill(graph="local").fit(branching_demos, library)
    assert skill.graph_.n_nodes == 4
    demo = branching_demos[0]
    out = switches(skill.runner().run(skill.observations(demo)))
    # it gets the shared prefix and the first branch right, then oscillates between 2 and 3
    # (each follows the other in some demonstration, so a local node cannot know it is done)
    assert out[:4] == demo.label_sequence()
    assert len(out) > 2 * len(demo.label_sequence())
    assert set(out[2:]) == {2, 3}
    assert all(a != b for a, b in itertools.pairwise(out[2:]))


def test_full_graph_shares_one_classifier_over_all_mps(branching_demos, library):
    skill = Skill(graph="full", classifier="lr").fit(branching_demos, library)
    assert skill.graph_.transition_matrix().all()
    assert all(e is skill.estimators_[0] for e in skill.estimators_)
    assert all(inp == (0, 1, 2, 3) for inp in skill.node_inputs_)


def test_goals_are_learned_per_mp_on_its_task_channels(branching_demos, library, goals):
    skill = Skill().fit(branching_demos, library)
    for lab, goal in goals.items():
        # demonstrations switch at 85-97 % of the way, all from one side: within 0.1
        assert np.abs(skill.goals_[lab] - goal).max() < 0.1
        assert skill.sigmas_[lab].shape == (3,) and np.all(skill.sigmas_[lab] > 0)


def test_goal_method_attractor_recovers_goals_of_early_switched_demonstrations(
    branching_demos, library, goals
):
    paper = Skill(goal_method="attractor").fit(branching_demos, library)
    for lab, goal in goals.items():
        assert np.abs(paper.goals_[lab] - goal).max() < 0.02


def test_node_inputs_are_the_features_of_the_mps_involved(branching_demos, library):
    skill = Skill().fit(branching_demos, library)
    g = skill.graph_
    for n in range(g.n_nodes):
        expected = {g.nodes[n], *(g.nodes[j] for j in g.successors(n))}
        assert set(skill.node_inputs_[n]) == expected
        assert skill.node_inputs_[n][0] == g.nodes[n]
        if skill.fast_[n] is not None:
            assert skill.fast_[n].n_features == len(expected)


def test_runner_decisions_equal_estimator_predict_on_node_features(branching_demos, library):
    skill = Skill(classifier="svm").fit(branching_demos, library)
    demo = branching_demos[1]
    obs = skill.observations(demo)
    for n in range(skill.graph_.n_nodes):
        if skill.estimators_[n] is None:
            continue
        X = skill.node_features(demo, n)
        expected = skill.estimators_[n].predict(X)
        r = skill.runner()
        got = []
        for o in obs:
            r.active_node = n  # evaluate this node's classifier at every sample
            got.append(r._fast[n].classes[r._fast[n].predict_one(r._rt[n].features(o))])
        np.testing.assert_array_equal(got, expected)


def test_extra_feature_channels_and_shared_features_feed_the_classifiers(goals):
    rng = np.random.default_rng(5)

    def gripper(labels, pos):
        return (labels == 1).astype(float)[:, None]  # "hand closed" during MP 1

    demos = [
        sequence_demonstration(
            [0, 1, 2],
            goals,
            rng,
            extra_channels={"hand": gripper, "object": lambda l, p: np.ones((len(l), 2))},
        )
        for _ in range(3)
    ]
    lib = MPLibrary(
        [
            MovementPrimitive(0, task="position"),
            MovementPrimitive(1, task="position", features="hand"),
            MovementPrimitive(2, task="position"),
        ]
    )
    skill = Skill(shared_features=["object"]).fit(demos, lib)
    n0 = skill.graph_.nodes_of(0)[0]
    assert skill.fast_[n0].n_features == 1 + 1 + 1 + 2  # gd(0), gd(1), hand, object
    assert [c for c, _ in skill.layout_] == ["position", "hand", "object"]
    assert skill.n_observation_ == 6
    out = skill.runner().run(skill.observations(demos[0]))
    assert switches(out) == [0, 1, 2]


def test_runner_accepts_mapping_observation_and_checks_shape(branching_demos, library):
    skill = Skill().fit(branching_demos, library)
    r = SkillRunner(skill)
    assert r.active_mp == 0
    # a mapping observation is the same observation as its array: same decisions all along
    demo = branching_demos[0]
    obs = skill.observations(demo)
    by_array = skill.runner().run(obs)
    by_mapping = [r.step({"position": list(o)}) for o in obs]
    assert by_mapping == list(by_array)
    assert switches(by_mapping) == demo.label_sequence()
    with pytest.raises(LearningValueError, match="shape"):
        r.step(np.zeros(4))
    with pytest.raises(DemonstrationError, match="lacks channel"):
        r.step({"velocity": [0, 0, 0]})
    r.reset()
    assert r.active_node == skill.initial_node() and r.n_switches == 0


def test_final_node_never_leaves(branching_demos, library):
    skill = Skill().fit(branching_demos, library)
    g = skill.graph_
    final = next(n for n in range(g.n_nodes) if not g.successors(n))
    r = skill.runner(start_node=final)
    for o in np.random.default_rng(0).normal(0, 2, (50, 3)):
        assert r.step(o) == g.nodes[final]


def test_fit_validates_inputs(branching_demos, library):
    with pytest.raises(LearningValueError, match="graph must be"):
        Skill(graph="tree").fit(branching_demos, library)
    with pytest.raises(LearningTypeError, match="MPLibrary"):
        Skill().fit(branching_demos, {0: "position"})
    with pytest.raises(DemonstrationError, match="not in the MP library"):
        Skill().fit(branching_demos, MPLibrary.uniform([0, 1, 2], task="position"))
    with pytest.raises(DemonstrationError, match="no channel"):
        Skill().fit(branching_demos, MPLibrary.uniform([0, 1, 2, 3], task="tool"))
    with pytest.raises(NotFittedError):
        Skill().runner()


def test_fit_is_deterministic(branching_demos, library):
    a = Skill(classifier="ivm").fit(branching_demos, library)
    b = Skill(classifier="ivm").fit(branching_demos, library)
    for fa, fb in zip(a.fast_, b.fast_, strict=True):
        if fa is not None:
            for k, v in fa.to_arrays().items():
                np.testing.assert_array_equal(v, fb.to_arrays()[k])


def test_string_labels_work_end_to_end():
    rng = np.random.default_rng(7)
    goals = {"reach": [0, 0, 0], "lift": [0, 0, 1], "place": [1, 0, 1]}
    demos = [sequence_demonstration(["reach", "lift", "place"], goals, rng) for _ in range(2)]
    skill = Skill(classifier="lr").fit(demos, MPLibrary.uniform(goals, task="position"))
    assert switches(skill.runner().run(skill.observations(demos[0]))) == ["reach", "lift", "place"]
    assert isinstance(demos[0], Demonstration)
