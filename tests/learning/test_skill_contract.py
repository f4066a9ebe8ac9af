"""The Skill's contract, clause by clause: its parameters, what it refuses and in which words,
what each option changes in the fit, and every inconsistency :meth:`Skill.from_fitted_state`
names (the loader's last line of defence against a hand-edited or foreign skill file).

Messages are matched whole (``^...$``): they are what a person reads when a file or a call is
wrong, so they are behaviour (tests/MUTATION.md).
"""

from __future__ import annotations

import dataclasses
import re

import numpy as np
import pytest
from sklearn.linear_model import LogisticRegression
from sklearn.pipeline import Pipeline
from sklearn.svm import SVC

from learning.demonstration import MovementPrimitive, MPLibrary
from learning.errors import (
    DemonstrationError,
    LearningTypeError,
    LearningValueError,
    NotFittedError,
)
from learning.features import learn_sigma
from learning.graph import SequenceGraph
from learning.skill import GOAL_METHODS, GRAPHS, NodeState, Skill
from learning.synthetic import sequence_demonstration
from learning.transitions import ConstantClassifier

DEFAULTS = {
    "graph": "global",
    "classifier": "svm",
    "classifier_params": None,
    "goal_method": "paper",
    "fold": True,
    "shared_features": (),
    "standardize": False,
    "max_samples_per_node": 3000,
    "sigma_max_samples": 2000,
    "sigma_floor": None,
    "random_state": 0,
}


def exact(text: str) -> str:
    return "^" + re.escape(text) + "$"


@pytest.fixture(scope="module")
def fitted(branching_demos, library):
    return Skill(classifier="lr").fit(branching_demos, library)


@pytest.fixture
def state(fitted):
    return fitted.fitted_state()


def rebuild(state, **changes):
    return Skill.from_fitted_state(dataclasses.replace(state, **changes))


# ------------------------------------------------------------------ parameters


def test_defaults_are_the_documented_ones_and_repr_shows_every_parameter():
    s = Skill()
    assert s.get_params() == DEFAULTS
    assert repr(s) == "Skill(" + ", ".join(f"{k}={v!r}" for k, v in DEFAULTS.items()) + ")"
    assert repr(Skill(graph="local", fold=False)).startswith("Skill(graph='local', classifier='svm'")


def test_every_parameter_is_stored_as_given():
    given = {k: f"v-{k}" for k in DEFAULTS}
    assert Skill(**given).get_params() == given


def test_bad_parameters_are_named_at_fit(branching_demos, library):
    with pytest.raises(LearningValueError, match=exact(f"graph must be one of {GRAPHS}, got 'tree'")):
        Skill(graph="tree").fit(branching_demos, library)
    with pytest.raises(LearningValueError,
                       match=exact(f"goal_method must be one of {GOAL_METHODS}, got 'median'")):
        Skill(goal_method="median").fit(branching_demos, library)
    with pytest.raises(LearningTypeError, match=exact(
            "classifier must be a name or a scikit-learn estimator, got int")):
        Skill(classifier=3).fit(branching_demos, library)
    with pytest.raises(LearningTypeError, match=exact("mp_library must be an MPLibrary, got dict")):
        Skill().fit(branching_demos, {0: "position"})


def test_bad_demonstrations_are_named(branching_demos, library):
    demo = branching_demos[0]
    not_a_list = exact("demonstrations must be a list of Demonstration objects")
    with pytest.raises(LearningTypeError, match=not_a_list):
        Skill().fit(demo, library)  # one demonstration, not a list of them
    with pytest.raises(LearningTypeError, match=not_a_list):
        Skill().fit(iter(branching_demos), library)
    with pytest.raises(DemonstrationError, match=exact("demonstrations is empty")):
        Skill().fit([], library)
    with pytest.raises(LearningTypeError,
                       match=exact("demonstrations[1] must be a Demonstration, got str")):
        Skill().fit([demo, "demo1"], library)
    small = MPLibrary.uniform([0, 1, 2], task="position")
    with pytest.raises(DemonstrationError, match=exact(
            "demonstrations[0] uses MP 3, which is not in the MP library (labels: [0, 1, 2])")):
        Skill().fit(branching_demos, small)
    assert Skill().fit(tuple(branching_demos), library).graph_.n_nodes > 0  # any sequence


def test_an_unfitted_skill_says_so():
    msg = exact("this Skill is not fitted; call fit(demonstrations, mp_library)")
    for call in (lambda s: s.runner(), lambda s: s.observation({}), lambda s: s.initial_node(),
                 lambda s: s.fitted_state()):
        with pytest.raises(NotFittedError, match=msg):
            call(Skill())


# ------------------------------------------------------------------ what the options change


def _pieces(demos, label):
    """Per activation of ``label``: its position samples (by hand, from the segments)."""
    out = []
    for demo in demos:
        for seg in demo.segments():
            if seg.label == label:
                out.append(demo.channel("position")[seg.slice])
    return out


def test_goal_method_mean_and_last_are_the_end_points_by_hand(branching_demos, library):
    mean = Skill(goal_method="mean", classifier="lr").fit(branching_demos, library)
    last = Skill(goal_method="last", classifier="lr").fit(branching_demos, library)
    paper = Skill(goal_method="paper", classifier="lr").fit(branching_demos, library)
    for lab in (0, 1, 2, 3):
        ends = np.array([p[-1] for p in _pieces(branching_demos, lab)])
        np.testing.assert_allclose(mean.goals_[lab], ends.mean(axis=0), rtol=0, atol=1e-12)
        np.testing.assert_allclose(last.goals_[lab], ends[-1], rtol=0, atol=1e-12)
        assert not np.allclose(paper.goals_[lab], mean.goals_[lab], rtol=0, atol=1e-9)


def test_goal_method_attractor_is_not_the_paper_estimate(branching_demos, library):
    att = Skill(goal_method="attractor", classifier="lr").fit(branching_demos, library)
    paper = Skill(goal_method="paper", classifier="lr").fit(branching_demos, library)
    assert any(not np.allclose(att.goals_[lab], paper.goals_[lab], rtol=0, atol=1e-6)
               for lab in (0, 1, 2, 3))


def test_sigma_is_learned_on_each_mp_s_own_activations_with_the_sample_cap(
        branching_demos, library):
    """The wiring, not the optimiser (tests/learning/test_learning_features.py has that): Σ of
    MP ``lab`` is ``learn_sigma`` over the activations of ``lab`` (picked by hand here from
    the segments) about its goal, with ``sigma_max_samples`` passed on."""
    for cap in (2000, 50):
        s = Skill(classifier="lr", sigma_max_samples=cap).fit(branching_demos, library)
        for lab in (0, 1, 2, 3):
            expect = learn_sigma(_pieces(branching_demos, lab), s.goals_[lab], cap)
            np.testing.assert_allclose(s.sigmas_[lab], expect, rtol=1e-12, atol=0)
    capped = Skill(classifier="lr", sigma_max_samples=50).fit(branching_demos, library)
    full = Skill(classifier="lr").fit(branching_demos, library)
    assert not np.allclose(capped.sigmas_[0], full.sigmas_[0], rtol=1e-6, atol=0)


def test_max_samples_per_node_caps_every_classifier_s_training_set(branching_demos, library):
    s = Skill(classifier="svm", max_samples_per_node=40).fit(branching_demos, library)
    fitted_svms = [e for e in s.estimators_ if isinstance(e, SVC)]
    assert fitted_svms
    for est in fitted_svms:
        assert est.shape_fit_[0] <= 40
    full = Skill(classifier="svm").fit(branching_demos, library)
    assert max(e.shape_fit_[0] for e in full.estimators_ if isinstance(e, SVC)) > 40


def test_a_node_with_one_class_in_its_data_gets_a_constant_classifier():
    est = Skill()._fit_estimator(np.zeros((5, 3)), np.full(5, 2, dtype=np.intp))
    assert isinstance(est, ConstantClassifier)
    assert est.predict(np.ones((4, 3))).tolist() == [2, 2, 2, 2]
    two = Skill(classifier="lr")._fit_estimator(
        np.array([[0.0], [0.1], [1.0], [1.1]]), np.array([0, 0, 1, 1]))
    assert isinstance(two, LogisticRegression)


def test_an_estimator_object_is_cloned_and_params_and_scaling_reach_it(branching_demos, library):
    template = LogisticRegression(C=0.37)
    s = Skill(classifier=template).fit(branching_demos, library)
    used = [e for e in s.estimators_ if e is not None and not isinstance(e, ConstantClassifier)]
    assert used and all(e is not template and e.C == 0.37 for e in used)
    assert not hasattr(template, "coef_")  # the template itself was never fitted
    named = Skill(classifier="svm", classifier_params={"C": 0.123}).fit(branching_demos, library)
    assert {e.C for e in named.estimators_ if isinstance(e, SVC)} == {0.123}
    scaled = Skill(classifier="lr", standardize=True).fit(branching_demos, library)
    pipes = [e for e in scaled.estimators_ if isinstance(e, Pipeline)]
    assert pipes and all(list(p.named_steps) == ["scale", "clf"] for p in pipes)
    assert not any(isinstance(e, Pipeline) for e in s.estimators_)


def test_full_graph_data_is_every_sample_labelled_with_its_active_node(branching_demos, library):
    s = Skill(graph="full", classifier="lr")
    s.fit(branching_demos, library)
    tables = [s._feature_table(d) for d in branching_demos]
    cols = s._columns(s.node_inputs_[0])
    X, y = s._full_data(s.graph_, tables, [d.segments() for d in branching_demos], cols)
    assert X.shape == (sum(len(d) for d in branching_demos), len(cols))
    expect = np.concatenate([
        np.concatenate([np.full(len(seg), s.graph_.nodes.index(seg.label)) for seg in d.segments()])
        for d in branching_demos])
    np.testing.assert_array_equal(y, expect)
    np.testing.assert_array_equal(X[: len(branching_demos[0])], tables[0][:, cols])


# ------------------------------------------------------------------ observation


def test_observation_is_the_layout_in_order_and_names_what_is_wrong(branching_demos, library):
    lib = MPLibrary([MovementPrimitive(0, task="position", features=("speed",)),
                     *(MovementPrimitive(k, task="position") for k in (1, 2, 3))])
    rng = np.random.default_rng(3)
    goals = {0: [0, 0, 0], 1: [1, 0, 0.5], 2: [1, 1, 0], 3: [0, 1, 0.5]}
    def speed(labels, pos):
        return np.linalg.norm(np.gradient(pos, axis=0), axis=1)[:, None] * [1.0, 2.0]

    demos = [sequence_demonstration([0, 1, 2, 3] if d % 2 else [0, 1, 3, 2], goals, rng,
                                    noise=0.002, extra_channels={"speed": speed})
             for d in range(4)]
    s = Skill(classifier="lr").fit(demos, lib)
    assert s.layout_ == [("position", 3), ("speed", 2)]
    np.testing.assert_array_equal(
        s.observation({"speed": [7, 8], "position": [1, 2, 3]}), [1, 2, 3, 7, 8])
    with pytest.raises(DemonstrationError, match=exact("observation lacks channel 'speed'")):
        s.observation({"position": [1, 2, 3]})
    with pytest.raises(DemonstrationError,
                       match=exact("observation channel 'speed' has 3 values, not 2")):
        s.observation({"position": [1, 2, 3], "speed": [1, 2, 3]})


# ------------------------------------------------------------------ from_fitted_state


def test_a_fitted_state_rebuilds_the_same_skill(fitted, state, branching_demos):
    again = Skill.from_fitted_state(state)
    assert again.get_params() == fitted.get_params()
    assert again.layout_ == fitted.layout_ and again.n_observation_ == fitted.n_observation_
    assert again.node_inputs_ == fitted.node_inputs_
    assert again.n_features_per_node_ == fitted.n_features_per_node_
    for demo in branching_demos:
        obs = fitted.observations(demo)
        assert again.runner().run(obs) == fitted.runner().run(obs)


def test_the_state_s_parameters_and_containers_are_checked(state):
    with pytest.raises(LearningValueError,
                       match=exact("params: unknown Skill parameter 'colour'")):
        rebuild(state, params={**state.params, "colour": "red", "zz": 1})
    with pytest.raises(LearningTypeError, match=exact("mp_library must be an MPLibrary")):
        rebuild(state, mp_library={})
    with pytest.raises(LearningTypeError, match=exact("graph must be a SequenceGraph")):
        rebuild(state, graph=None)
    with pytest.raises(LearningTypeError, match=exact("metadata must be a dict")):
        rebuild(state, metadata=[])


@pytest.mark.parametrize("entry", [(3, 3), ("position", 0), ("position", True),
                                   ("position", 2.0)])
def test_a_bad_layout_entry_is_named(state, entry):
    with pytest.raises(LearningValueError,
                       match=exact(f"layout: entry {entry!r} is not (channel, width >= 1)")):
        rebuild(state, layout=[entry])


def test_a_layout_that_does_not_carry_the_mps_is_named(state):
    with pytest.raises(LearningValueError, match=exact("layout: lacks channel 'position' of MP 0")):
        rebuild(state, layout=[("velocity", 3)])
    with pytest.raises(LearningValueError, match=exact(
            "layout: channel 'position' has 2 columns, MP 0 uses column 2")):
        lib = MPLibrary([MovementPrimitive(k, task=[("position", (0, 1, 2))]) for k in range(4)])
        rebuild(state, layout=[("position", 2)], mp_library=lib)
    with pytest.raises(LearningValueError, match=exact("layout: lacks shared channel 'force'")):
        rebuild(state, shared_features=[("force", None)])
    with pytest.raises(LearningValueError,
                       match=exact("mp_order: MP 9 is not in the MP library")):
        rebuild(state, mp_order=[*state.mp_order, 9])


def test_goals_that_do_not_match_the_mps_are_named(state):
    goals = dict(state.goals)
    del goals[3]
    with pytest.raises(LearningValueError, match=exact(
            "goals: given for MPs [0, 1, 2], the skill's goal MPs are [0, 1, 2, 3]")):
        rebuild(state, goals=goals)
    sigmas = dict(state.sigmas)
    del sigmas[1]
    with pytest.raises(LearningValueError, match=r"^goals: given for MPs \[0, 1, 2, 3\]"):
        rebuild(state, sigmas=sigmas)
    with pytest.raises(LearningValueError, match=exact(
            "goals: goal/sigma of MP 2 have shapes (2,)/(3,), the MP has 3 task dimensions")):
        rebuild(state, goals={**state.goals, 2: np.zeros(2)})
    with pytest.raises(LearningValueError, match=exact(
            "goals: goal/sigma of MP 2 have shapes (3,)/(4,), the MP has 3 task dimensions")):
        rebuild(state, sigmas={**state.sigmas, 2: np.ones(4)})
    bad = exact("goals: goal or sigma of MP 1 is not finite/positive")
    for change in ({"goals": {**state.goals, 1: [0.0, np.nan, 0.0]}},
                   {"sigmas": {**state.sigmas, 1: [1.0, 0.0, 1.0]}},
                   {"sigmas": {**state.sigmas, 1: [1.0, np.inf, 1.0]}}):
        with pytest.raises(LearningValueError, match=bad):
            rebuild(state, **change)
    ok = rebuild(state, sigmas={**state.sigmas, 1: np.full(3, 1e-300)})  # tiny but positive
    assert ok.sigmas_[1].min() > 0


def _graph(g, **changes):
    """A copy of ``g`` with fields overwritten after construction (as a file's loader might
    hand over a graph that its own checks never saw)."""
    out = SequenceGraph(nodes=list(g.nodes), edges=dict(g.edges), initial=list(g.initial),
                        walks=[list(w) for w in g.walks], kind=g.kind)
    for name, value in changes.items():
        setattr(out, name, value)
    return out


def test_a_graph_that_does_not_fit_the_skill_is_named(state):
    g = state.graph
    m = g.n_nodes
    with pytest.raises(LearningValueError, match=exact("graph: node MP 0 is not in mp_order")):
        rebuild(state, mp_order=[1, 2, 3], goals={k: v for k, v in state.goals.items() if k},
                sigmas={k: v for k, v in state.sigmas.items() if k})
    outside = exact(f"graph: {{}} refer to nodes outside 0..{m - 1}")
    with pytest.raises(LearningValueError, match=outside.replace(r"\{\}", "initial")):
        rebuild(state, graph=_graph(g, initial=[m]))
    with pytest.raises(LearningValueError, match=outside.replace(r"\{\}", "initial")):
        rebuild(state, graph=_graph(g, initial=[-1]))
    with pytest.raises(LearningValueError, match=outside.replace(r"\{\}", "edges")):
        rebuild(state, graph=_graph(g, edges={**g.edges, (0, m): []}))
    with pytest.raises(LearningValueError, match=outside.replace(r"\{\}", "walks")):
        rebuild(state, graph=_graph(g, walks=[*g.walks, [0, m]]))
    with pytest.raises(LearningValueError, match=exact("graph: a walk is empty")):
        rebuild(state, graph=_graph(g, walks=[*g.walks, []]))
    last = _graph(g, initial=[m - 1], walks=[[m - 1]])  # in range at the top end
    assert rebuild(state, graph=last).initial_node() == m - 1


def test_nodes_that_do_not_fit_the_graph_are_named(state):
    nodes = state.nodes
    m = len(nodes)
    with pytest.raises(LearningValueError,
                       match=exact(f"nodes: {m - 1} entries for a graph of {m} nodes")):
        rebuild(state, nodes=nodes[:-1])
    k = next(i for i, ns in enumerate(nodes) if ns is not None)
    ns = nodes[k]

    def with_node(new):
        return rebuild(state, nodes=[*nodes[:k], new, *nodes[k + 1:]])

    with pytest.raises(LearningValueError,
                       match=exact(f"nodes[{k}]: input MP 7 is not in mp_order")):
        with_node(dataclasses.replace(ns, inputs=(*ns.inputs, 7)))
    with pytest.raises(LearningValueError, match=exact(
            f"nodes[{k}]: declares {ns.n_features + 1} features, its inputs give {ns.n_features}")):
        with_node(dataclasses.replace(ns, n_features=ns.n_features + 1))
    with pytest.raises(LearningTypeError,
                       match=exact(f"nodes[{k}]: decision is not a DecisionState")):
        with_node(dataclasses.replace(ns, decision={"kind": "lr"}))
    for j in (k, -1, "0", None if k == 0 else k + 1):
        if j is None:
            continue
        with pytest.raises(LearningValueError,
                           match=exact(f"nodes[{k}]: same_as {j!r} is not an earlier node")):
            with_node(NodeState(ns.inputs, ns.n_features, same_as=j))


def test_a_node_s_classifier_that_does_not_fit_it_is_named(state):
    nodes = state.nodes
    k = next(i for i, ns in enumerate(nodes) if ns is not None)
    ns = nodes[k]
    dec = ns.decision
    m = len(nodes)

    def with_decision(d):
        return rebuild(state, nodes=[*nodes[:k], dataclasses.replace(ns, decision=d),
                                     *nodes[k + 1:]])

    bigger = dataclasses.replace(dec, n_features=dec.n_features + 1,
                                 arrays={**dec.arrays, "coef": np.zeros(
                                     (dec.arrays["coef"].shape[0], dec.n_features + 1))})
    with pytest.raises(LearningValueError, match=exact(
            f"nodes[{k}]: classifier expects {dec.n_features + 1} features, "
            f"the node has {dec.n_features}")):
        with_decision(bigger)
    far = dataclasses.replace(dec, classes=np.array([*dec.classes[:-1], m]))
    with pytest.raises(LearningValueError,
                       match=exact(f"nodes[{k}]: classifier decides nodes outside 0..{m - 1}")):
        with_decision(far)
    broken = dataclasses.replace(dec, arrays={})
    with pytest.raises(LearningValueError, match=rf"^nodes\[{k}\]: "):
        with_decision(broken)


def test_a_shared_classifier_must_share_its_inputs(branching_demos, library):
    s = Skill(graph="full", classifier="lr").fit(branching_demos, library)
    st = s.fitted_state()
    shared = [n for n, ns in enumerate(st.nodes) if ns is not None and ns.same_as is not None]
    assert shared and all(st.nodes[n].same_as == 0 for n in shared)
    again = Skill.from_fitted_state(st)
    assert all(again.fast_[n] is again.fast_[0] for n in shared)
    n = shared[0]
    fewer = NodeState(st.nodes[0].inputs[:-1], 0, same_as=0)
    fewer = dataclasses.replace(fewer, n_features=len(s._columns(fewer.inputs)))
    with pytest.raises(LearningValueError,
                       match=exact(f"nodes[{n}]: shares node 0's classifier, not its inputs")):
        Skill.from_fitted_state(dataclasses.replace(
            st, nodes=[*st.nodes[:n], fewer, *st.nodes[n + 1:]]))


def test_a_node_without_successors_is_rebuilt_with_its_inputs(fitted, state):
    none = [n for n, ns in enumerate(state.nodes) if ns is None]
    assert none
    again = Skill.from_fitted_state(state)
    for n in none:
        assert again.fast_[n] is None and again.estimators_[n] is None
        assert again.node_inputs_[n] == fitted.node_inputs_[n]
        assert again.n_features_per_node_[n] == fitted.n_features_per_node_[n]


def test_metadata_is_copied_not_shared(state):
    meta = {"operator": "ada"}
    s = rebuild(state, metadata=meta)
    meta["operator"] = "bob"
    assert s.metadata_ == {"operator": "ada"}


# ------------------------------------------------------------------ what a state may hold


def test_unknown_parameters_of_any_key_type_are_named_in_a_stable_order(state):
    with pytest.raises(LearningValueError, match=exact("params: unknown Skill parameter 5")):
        rebuild(state, params={**state.params, 5: 1, "zz": 2})  # sorted as text: "5" < "zz"


def test_bad_shared_features_are_named_as_such(state):
    with pytest.raises(DemonstrationError, match=exact(
            "shared_features: channel name '' must be a non-empty str")):
        rebuild(state, shared_features=[("", None)])


def test_a_one_column_channel_is_a_valid_layout_entry(state):
    s = rebuild(state, layout=[*state.layout, ("gripper", 1)])
    assert s.layout_[-1] == ("gripper", 1) and s.n_observation_ == 4


def test_goals_of_mixed_label_types_are_listed_sorted_as_text(state):
    with pytest.raises(LearningValueError, match=exact(
            "goals: given for MPs [0, 1, 2, 3, 'x'], the skill's goal MPs are [0, 1, 2, 3]")):
        rebuild(state, goals={**state.goals, "x": np.zeros(3)})


def test_goals_given_as_integers_are_kept_as_floats(state):
    s = rebuild(state, goals={k: [int(round(x)) for x in v] for k, v in state.goals.items()},
                sigmas={k: [1] * len(v) for k, v in state.sigmas.items()})
    for lab in s.goals_:
        assert s.goals_[lab].dtype == np.float64 and s.sigmas_[lab].dtype == np.float64


def _demos_with(extra=None, seed=5):
    rng = np.random.default_rng(seed)
    goals = {0: [0, 0, 0], 1: [1, 0, 0.5], 2: [1, 1, 0], 3: [0, 1, 0.5]}
    return [sequence_demonstration([0, 1, 2, 3] if d % 2 else [0, 1, 3, 2], goals, rng,
                                   noise=0.002, extra_channels=extra) for d in range(4)]


def test_an_mp_on_some_columns_of_a_channel_round_trips():
    """MP 0's task is columns 0 and 1 of ``position``: two task dimensions, not three."""
    lib = MPLibrary([MovementPrimitive(0, task=[("position", (0, 1))]),
                     *(MovementPrimitive(k, task="position") for k in (1, 2, 3))])
    demos = _demos_with()
    s = Skill(classifier="lr").fit(demos, lib)
    assert s.goals_[0].shape == (2,) and s.goals_[1].shape == (3,)
    again = Skill.from_fitted_state(s.fitted_state())
    obs = s.observations(demos[1])
    assert again.runner().run(obs) == s.runner().run(obs)


def test_a_feature_only_mp_needs_no_task_channel_in_the_layout():
    """MP 1 contributes no goal distance (``goal_distance=False``): its task channel "tool"
    is in no demonstration and in no layout, the MPs after it still get their goals, and the
    skill fits and rebuilds."""
    lib = MPLibrary([MovementPrimitive(0, task="position"),
                     MovementPrimitive(1, task="tool", features="position", goal_distance=False),
                     *(MovementPrimitive(k, task="position") for k in (2, 3))])
    demos = _demos_with()
    s = Skill(classifier="lr").fit(demos, lib)
    assert sorted(s.goals_) == [0, 2, 3] and s.layout_ == [("position", 3)]
    again = Skill.from_fitted_state(s.fitted_state())
    assert again.layout_ == [("position", 3)]


def test_observation_places_every_channel_at_its_offset():
    def c2(labels, pos):
        return pos[:, :2] * 2.0

    def c1(labels, pos):
        return pos[:, 0] * 3.0

    lib = MPLibrary([MovementPrimitive(0, task="position", features=("c2", "c1")),
                     *(MovementPrimitive(k, task="position") for k in (1, 2, 3))])
    s = Skill(classifier="lr").fit(_demos_with({"c2": c2, "c1": c1}), lib)
    assert s.layout_ == [("position", 3), ("c2", 2), ("c1", 1)]
    np.testing.assert_array_equal(
        s.observation({"c1": [9], "c2": [7, 8], "position": [1, 2, 3]}), [1, 2, 3, 7, 8, 9])


def test_shared_features_are_named_as_such_at_fit(branching_demos, library):
    with pytest.raises(DemonstrationError, match=exact(
            "shared_features: channel name '' must be a non-empty str")):
        Skill(shared_features=[("", None)]).fit(branching_demos, library)


def test_a_channel_whose_width_changes_between_demonstrations_is_named():
    def wide(labels, pos):
        return pos[:, :2]

    def narrow(labels, pos):
        return pos[:, :1]

    lib = MPLibrary([MovementPrimitive(0, task="position", features="extra"),
                     *(MovementPrimitive(k, task="position") for k in (1, 2, 3))])
    demos = _demos_with({"extra": wide})[:2] + _demos_with({"extra": narrow}, seed=6)[:1]
    with pytest.raises(DemonstrationError, match=exact(
            "channel 'extra' has 1 columns in demonstrations[2] but 2 in an earlier one")):
        Skill(classifier="lr").fit(demos, lib)


def test_the_runner_counts_its_switches_and_refuses_a_start_outside_the_graph(
        fitted, branching_demos):
    m = fitted.graph_.n_nodes
    r = fitted.runner()
    r.run(fitted.observations(branching_demos[0]))
    assert r.n_switches == len(branching_demos[0].label_sequence()) - 1 == 3
    for bad in (m, -1):
        with pytest.raises(LearningValueError, match=exact(f"start_node {bad} outside 0..{m - 1}")):
            fitted.runner(start_node=bad)
    assert fitted.runner(start_node=m - 1).active_node == m - 1


def test_the_initial_node_is_where_most_demonstrations_started(library):
    """Two demonstrations start at MP 1, one at MP 0: the skill starts at MP 1's node, which
    is not the lowest-numbered start node (so neither "the first" nor "any" would pass)."""
    rng = np.random.default_rng(2)
    goals = {0: [0, 0, 0], 1: [1, 0, 0.5], 2: [1, 1, 0], 3: [0, 1, 0.5]}
    demos = [sequence_demonstration(seq, goals, rng, noise=0.002)
             for seq in ([0, 1, 2, 3], [1, 2, 3], [1, 3, 2])]
    s = Skill(classifier="lr").fit(demos, library)
    nodes = s.graph_.nodes
    starts = sorted({w[0] for w in s.graph_.walks})
    assert [nodes[n] for n in starts] == [0, 1]  # MP 0's start node has the lower index
    assert nodes[s.initial_node()] == 1


def test_goal_method_attractor_fits_on_the_demonstrations_own_time(branching_demos, library):
    """The attractor fit reads the samples' times: with the same samples at non-uniform times
    (time warped, t -> t^1.3), the goals are those of ``fit_attractor_goals`` on the warped
    times, and differ from a fit that assumes uniform sampling."""
    from learning.demonstration import Demonstration
    from learning.goals import fit_attractor_goals

    warped = [Demonstration((d.time + 0.01) ** 1.3, {"position": d.channel("position")},
                            d.labels) for d in branching_demos]
    s = Skill(goal_method="attractor", classifier="lr").fit(warped, library)
    for lab in (0, 1):
        pieces, times = [], []
        for d in warped:
            for seg in d.segments():
                if seg.label == lab:
                    pieces.append(d.channel("position")[seg.slice])
                    times.append(d.time[seg.slice])
        np.testing.assert_allclose(s.goals_[lab], fit_attractor_goals(pieces, times),
                                   rtol=0, atol=1e-12)
    uniform = Skill(goal_method="attractor", classifier="lr").fit(branching_demos, library)
    assert any(not np.allclose(s.goals_[lab], uniform.goals_[lab], rtol=0, atol=1e-6)
               for lab in (0, 1, 2, 3))


def test_the_training_subsample_is_seeded_by_random_state(branching_demos, library):
    def support(seed):
        s = Skill(classifier="svm", max_samples_per_node=40, random_state=seed)
        s.fit(branching_demos, library)
        return [e.support_vectors_ for e in s.estimators_ if isinstance(e, SVC)]

    a, b, c = support(0), support(0), support(1)
    for x, y in zip(a, b, strict=True):
        np.testing.assert_array_equal(x, y)
    assert any(x.shape != z.shape or not np.array_equal(x, z) for x, z in zip(a, c, strict=True))


def test_a_one_class_node_s_constant_classifier_knows_its_width():
    from learning.transitions import decision_state

    for n in (1, 5):
        est = Skill()._fit_estimator(np.zeros((n, 3)), np.full(n, 2, dtype=np.intp))
        dec = decision_state(est)
        assert dec.kind == "constant" and dec.n_features == 3
        assert [int(c) for c in dec.classes] == [2]


def test_the_graph_option_picks_the_graph(branching_demos, library):
    for kind in GRAPHS:
        assert Skill(graph=kind, classifier="lr").fit(branching_demos, library).graph_.kind == kind


def test_fold_false_keeps_the_repetitions_unfolded(library):
    """0 1 0 1 2 3: folded, the repeated 0 1 is one loop (4 nodes); unfolded, six nodes."""
    rng = np.random.default_rng(4)
    goals = {0: [0, 0, 0], 1: [1, 0, 0.5], 2: [1, 1, 0], 3: [0, 1, 0.5]}
    demos = [sequence_demonstration([0, 1, 0, 1, 2, 3], goals, rng, noise=0.002)
             for _ in range(2)]
    folded = Skill(classifier="lr").fit(demos, library)
    unfolded = Skill(classifier="lr", fold=False).fit(demos, library)
    assert folded.graph_.n_nodes < unfolded.graph_.n_nodes == 6


def test_runner_decisions_equal_predict_with_feature_channels_and_column_subsets():
    """Per node, the control thread's feature vector (goal distances first, then the feature
    channels, some of them column subsets) feeds the same decision as ``predict`` on the
    training table's columns, at every sample."""
    def c2(labels, pos):
        return np.stack([pos[:, 0] * 2.0, pos[:, 1] - pos[:, 2]], axis=1)

    lib = MPLibrary([MovementPrimitive(0, task="position", features=[("c2", (1,))]),
                     MovementPrimitive(1, task="position", features="c2"),
                     *(MovementPrimitive(k, task="position") for k in (2, 3))])
    demos = _demos_with({"c2": c2})
    s = Skill(classifier="lr").fit(demos, lib)
    demo = demos[1]
    obs = s.observations(demo)
    checked = 0
    for n in range(s.graph_.n_nodes):
        if s.estimators_[n] is None:
            continue
        expected = s.estimators_[n].predict(s.node_features(demo, n))
        r = s.runner()
        got = [r._fast[n].classes[r._fast[n].predict_one(r._rt[n].features(o))] for o in obs]
        np.testing.assert_array_equal(got, expected)
        checked += 1
    assert checked >= 2
    assert s.n_features_per_node_[0] == 2 + 1 + 2  # goal distances of 0 and 1, c2[1], c2


def test_random_state_reaches_every_classifier(branching_demos, library):
    s = Skill(classifier="svm", random_state=7).fit(branching_demos, library)
    svms = [e for e in s.estimators_ if isinstance(e, SVC)]
    assert svms and {e.random_state for e in svms} == {7}
