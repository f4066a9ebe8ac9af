"""The learned sequential skill: goals, sequence graph and per-node transition classifiers.

``Skill(...).fit(demonstrations, mp_library)`` runs the paper's three stages:

1. **Goals** — for every MP, :func:`learning.goals.learn_goals` on its task channels over all
   of its activations (or a baseline / the attractor-fit extension, ``goal_method``); then the
   diagonal ``Σ`` of its goal-distance feature (:func:`learning.features.learn_sigma`).
2. **Sequence graph** — ``graph="global"`` (default), ``"local"`` or ``"full"`` (the paper's
   fully connected baseline).
3. **Transition classifiers** — one per node with successors
   (:mod:`learning.transitions`); inputs are the features of the MPs involved: the node's own
   MP first, then its successors' MPs in node order (each MP once), each contributing its
   goal-distance feature (if it has one) and its own feature channels; then the skill's
   ``shared_features`` channels.

For the fully connected graph, history is not used at all (that is the baseline's point): every
node gets the same classifier, trained on every sample of every demonstration with the node
active at that sample as its class, on the features of all MPs.

State: :meth:`Skill.fitted_state` gives a fitted skill as plain data (:class:`SkillState`;
each node's classifier as a :class:`~learning.transitions.DecisionState`) and
:meth:`Skill.from_fitted_state` rebuilds it — the interface :mod:`learning.io` uses.

:class:`SkillRunner` holds the active node and decides once per control tick with the fast
numpy path. Observations are flat vectors laid out as ``Skill.layout_`` (a list of
``(channel, width)``; :meth:`Skill.observation` builds one from a mapping), so the control
thread does no dictionary work.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np
from sklearn.base import BaseEstimator, clone
from sklearn.pipeline import Pipeline
from sklearn.preprocessing import StandardScaler

from .demonstration import Demonstration, MPLibrary, _selection
from .errors import DemonstrationError, LearningTypeError, LearningValueError, NotFittedError
from .features import goal_distance, learn_sigma
from .goals import fit_attractor_goals, goal_last_sample, goal_mean_end_points, learn_goals
from .graph import SequenceGraph, full_graph, global_graph, local_graph
from .transitions import (
    ConstantClassifier,
    DecisionState,
    FastClassifier,
    compile_fast,
    decision_state,
    estimator_from_state,
    fast_from_arrays,
    fast_from_state,
    make_estimator,
    node_training_pieces,
    subsample_indices,
)

__all__ = ["GOAL_METHODS", "GRAPHS", "NodeState", "Skill", "SkillRunner", "SkillState"]

GRAPHS = ("global", "local", "full")
GOAL_METHODS = ("paper", "attractor", "mean", "last")


class Skill:
    """A sequential skill learned from kinesthetic demonstrations (scikit-learn style).

    Parameters
    ----------
    graph : {"global", "local", "full"}, default "global"
    classifier : {"svm", "lr", "klr", "ivm", "gmm"} or estimator, default "svm"
        A name (see :func:`learning.transitions.make_estimator`) or an unfitted estimator that
        :func:`~learning.transitions.compile_fast` supports (it is cloned per node).
    classifier_params : dict, optional
        Overrides of the named classifier's defaults.
    goal_method : {"paper", "attractor", "mean", "last"}, default "paper"
        ``"paper"``: eqs. 1-10; ``"attractor"``: the attractor-fit extension; ``"mean"`` and
        ``"last"``: the baselines.
    fold : bool, default True
        Fold repetitions in the global graph.
    shared_features : channel selection, optional
        Feature channels given to every node's classifier (e.g. object pose).
    standardize : bool, default False
        Put a ``StandardScaler`` before each classifier (goal-distance features are already in
        ``[0, 1]``; raw channels may need it).
    max_samples_per_node : int or None, default 3000
        Training samples per node classifier, a seeded class-stratified subsample (bounds the
        cost of SVM/kernel training on long recordings).
    sigma_max_samples : int, default 2000
        See :func:`learning.features.learn_sigma`.
    sigma_floor : float or mapping channel -> float, optional
        Smallest standard deviation of each task dimension in ``Σ`` (a reading the paper
        leaves open): a dimension the teacher held constant (e.g. the tool kept palm down)
        gets a tiny learned ``Σ``, and its goal-distance feature then saturates at a
        deviation far below what the robot's controller can hold, so the MP never "arrives".
        The floor is the precision the reproduction can achieve (e.g. 1 cm, 0.05 for
        quaternion components). Default: no floor.
    random_state : int, default 0

    Attributes
    ----------
    mp_library_ : MPLibrary
    goals_ : dict label -> ndarray, shape (n_task_dims,)
    sigmas_ : dict label -> ndarray, shape (n_task_dims,)
        Diagonal of each MP's ``Σ``.
    graph_ : SequenceGraph
    node_inputs_ : list of tuple of labels
        Per node, the MPs whose features feed its classifier.
    estimators_ : list of estimator or None
        Per node (``None``: no successors, the node never leaves).
    fast_ : list of FastClassifier or None
    layout_ : list of (str, int)
        Channel order and widths of the flat observation vector.
    n_features_per_node_ : list of int
    metadata_ : dict
        Free-form JSON stored with the skill by :func:`learning.io.save_skill` (``{}`` after
        ``fit``; restored by :func:`learning.io.load_skill`).
    """

    def __init__(
        self,
        graph="global",
        classifier="svm",
        classifier_params=None,
        goal_method="paper",
        fold=True,
        shared_features=(),
        standardize=False,
        max_samples_per_node=3000,
        sigma_max_samples=2000,
        sigma_floor=None,
        random_state=0,
    ):
        self.graph = graph
        self.classifier = classifier
        self.classifier_params = classifier_params
        self.goal_method = goal_method
        self.fold = fold
        self.shared_features = shared_features
        self.standardize = standardize
        self.max_samples_per_node = max_samples_per_node
        self.sigma_max_samples = sigma_max_samples
        self.sigma_floor = sigma_floor
        self.random_state = random_state

    def get_params(self, deep: bool = False) -> dict:
        return {
            k: getattr(self, k)
            for k in (
                "graph",
                "classifier",
                "classifier_params",
                "goal_method",
                "fold",
                "shared_features",
                "standardize",
                "max_samples_per_node",
                "sigma_max_samples",
                "sigma_floor",
                "random_state",
            )
        }

    def __repr__(self) -> str:
        p = ", ".join(f"{k}={v!r}" for k, v in self.get_params().items())
        return f"Skill({p})"

    # ------------------------------------------------------------------ validation

    def _check_params(self) -> None:
        if self.graph not in GRAPHS:
            raise LearningValueError(f"graph must be one of {GRAPHS}, got {self.graph!r}")
        if self.goal_method not in GOAL_METHODS:
            raise LearningValueError(
                f"goal_method must be one of {GOAL_METHODS}, got {self.goal_method!r}"
            )
        if not isinstance(self.classifier, str | BaseEstimator):
            raise LearningTypeError(
                "classifier must be a name or a scikit-learn estimator, got "
                f"{type(self.classifier).__name__}"
            )

    @staticmethod
    def _check_demos(demonstrations, lib: MPLibrary) -> list[Demonstration]:
        if isinstance(demonstrations, Demonstration) or not isinstance(demonstrations, Sequence):
            raise LearningTypeError("demonstrations must be a list of Demonstration objects")
        if len(demonstrations) == 0:
            raise DemonstrationError("demonstrations is empty")
        for d, demo in enumerate(demonstrations):
            if not isinstance(demo, Demonstration):
                raise LearningTypeError(
                    f"demonstrations[{d}] must be a Demonstration, got {type(demo).__name__}"
                )
            for lab in demo.label_sequence():
                if lab not in lib:
                    raise DemonstrationError(
                        f"demonstrations[{d}] uses MP {lab!r}, which is not in the MP library "
                        f"(labels: {lib.labels})"
                    )
        return list(demonstrations)

    # ------------------------------------------------------------------ fit

    def fit(self, demonstrations, mp_library) -> Skill:
        """Learn goals, the sequence graph and the node classifiers.

        Parameters
        ----------
        demonstrations : list of Demonstration
        mp_library : MPLibrary

        Returns
        -------
        self
        """
        self._check_params()
        if not isinstance(mp_library, MPLibrary):
            raise LearningTypeError(
                f"mp_library must be an MPLibrary, got {type(mp_library).__name__}"
            )
        demos = self._check_demos(demonstrations, mp_library)
        shared = _selection(self.shared_features, "shared_features")
        self.mp_library_ = mp_library
        self.shared_features_ = shared
        self.metadata_ = {}
        used = []
        for demo in demos:
            for lab in demo.label_sequence():
                if lab not in used:
                    used.append(lab)
        order = [lab for lab in mp_library.labels if lab in used]
        self.layout_ = self._make_layout(demos, order, shared)
        self._set_table(order)
        segs_per_demo = [demo.segments() for demo in demos]

        # 1. goals and Σ
        self.goals_, self.sigmas_ = {}, {}
        for lab in order:
            mp = mp_library[lab]
            if not mp.goal_distance:
                continue
            pieces, times = [], []
            for demo, segs in zip(demos, segs_per_demo, strict=True):
                state = mp.task_state(demo)
                for seg in segs:
                    if seg.label == lab:
                        pieces.append(state[seg.slice])
                        times.append(demo.time[seg.slice])
            goal = self._learn_goal(pieces, times)
            self.goals_[lab] = goal
            sigma = learn_sigma(pieces, goal, self.sigma_max_samples)
            floor = self._sigma_floor(mp, demos[0])
            self.sigmas_[lab] = sigma if floor is None else np.maximum(sigma, floor**2)

        # 2. graph
        if self.graph == "global":
            g = global_graph(demos, fold=self.fold)
        elif self.graph == "local":
            g = local_graph(demos)
        else:
            g = full_graph(order, demos)
        self.graph_ = g

        # 3. classifiers
        tables = [self._feature_table(demo) for demo in demos]
        m = g.n_nodes
        self.node_inputs_ = []
        self.estimators_ = []
        self.fast_ = []
        self.n_features_per_node_ = []
        shared_est = None
        for n in range(m):
            if self.graph == "full":
                mps = tuple(order)
            else:
                mps = tuple(dict.fromkeys([g.nodes[n], *(g.nodes[j] for j in g.successors(n))]))
            self.node_inputs_.append(mps)
            cols = self._columns(mps)
            self.n_features_per_node_.append(len(cols))
            if self.graph == "full":
                if shared_est is None:
                    X, y = self._full_data(g, tables, segs_per_demo, cols)
                    shared_est = self._fit_estimator(X, y)
                est = shared_est
            else:
                pieces = node_training_pieces(g, n)
                if not pieces:
                    self.estimators_.append(None)
                    self.fast_.append(None)
                    continue
                X = np.concatenate(
                    [tables[d][segs_per_demo[d][k].slice][:, cols] for d, k, _ in pieces]
                )
                y = np.concatenate(
                    [np.full(len(segs_per_demo[d][k]), c, dtype=np.intp) for d, k, c in pieces]
                )
                est = self._fit_estimator(X, y)
            self.estimators_.append(est)
            self.fast_.append(compile_fast(est))
        self._build_runtime()
        return self

    def _sigma_floor(self, mp, demo) -> np.ndarray | None:
        """Per task dimension, the smallest standard deviation Σ may have (or None)."""
        f = self.sigma_floor
        if f is None:
            return None
        widths = []
        for ch, dims in mp.task_channels:
            w = len(dims) if dims is not None else demo.channel(ch).reshape(len(demo), -1).shape[1]
            v = f.get(ch) if isinstance(f, Mapping) else f
            widths.append(np.full(w, 0.0 if v is None else float(v)))
        out = np.concatenate(widths) if widths else np.zeros(0)
        return out if np.any(out > 0) else None

    def _learn_goal(self, pieces, times) -> np.ndarray:
        if self.goal_method == "paper":
            return learn_goals(pieces)
        if self.goal_method == "attractor":
            return fit_attractor_goals(pieces, times)
        if self.goal_method == "mean":
            return goal_mean_end_points(pieces)
        return goal_last_sample(pieces)

    def _fit_estimator(self, X, y):
        idx = subsample_indices(y, self.max_samples_per_node, self.random_state)
        X, y = X[idx], y[idx]
        if np.unique(y).size < 2:
            return ConstantClassifier(int(y[0]), X.shape[1])
        if isinstance(self.classifier, str):
            est = make_estimator(
                self.classifier, self.random_state, **(self.classifier_params or {})
            )
        else:
            est = clone(self.classifier)
        if self.standardize:
            est = Pipeline([("scale", StandardScaler()), ("clf", est)])
        return est.fit(X, y)

    def _full_data(self, g, tables, segs_per_demo, cols):
        Xs, ys = [], []
        for d, w in enumerate(g.walks):
            for k, node in enumerate(w):
                seg = segs_per_demo[d][k]
                Xs.append(tables[d][seg.slice][:, cols])
                ys.append(np.full(len(seg), node, dtype=np.intp))
        return np.concatenate(Xs), np.concatenate(ys)

    # ------------------------------------------------------------------ features

    def _make_layout(self, demos, order, shared) -> list[tuple[str, int]]:
        """Channels of the observation vector in order of first use, with their widths."""
        lib = self.mp_library_
        names: list[str] = []
        for lab in order:
            mp = lib[lab]
            sels = (mp.task_channels if mp.goal_distance else ()) + mp.feature_channels
            for ch, _ in sels:
                if ch not in names:
                    names.append(ch)
        for ch, _ in shared:
            if ch not in names:
                names.append(ch)
        widths = {}
        for d, demo in enumerate(demos):
            for ch in names:
                w = demo.channel(ch).shape[1]
                if widths.setdefault(ch, w) != w:
                    raise DemonstrationError(
                        f"channel {ch!r} has {w} columns in demonstrations[{d}] but "
                        f"{widths[ch]} in an earlier one"
                    )
        return [(ch, widths[ch]) for ch in names]

    def _set_table(self, order) -> None:
        """Columns of the feature table per MP (``None``: the shared features), from the layout.

        Per MP in ``order``: its goal-distance feature (if it has one), then its own feature
        channels; then the shared channels.
        """
        widths = dict(self.layout_)

        def width(selection) -> int:
            return sum(widths[ch] if dims is None else len(dims) for ch, dims in selection)

        self._table_order_ = list(order)
        self._table_cols_ = {}
        c = 0
        for lab in order:
            mp = self.mp_library_[lab]
            n_cols = (1 if mp.goal_distance else 0) + width(mp.feature_channels)
            self._table_cols_[lab] = list(range(c, c + n_cols))
            c += n_cols
        n_sh = width(self.shared_features_)
        self._table_cols_[None] = list(range(c, c + n_sh))

    def _columns(self, mps) -> list[int]:
        """Columns of the feature table that feed a node with input MPs ``mps``.

        Order: the goal-distance features of ``mps`` (in order), then their own feature
        channels (in order), then the shared features — so the control thread writes the
        goal-distance block with one vector operation.
        """
        gd: list[int] = []
        raw: list[int] = []
        for lab in mps:
            cols = self._table_cols_[lab]
            if lab in self.goals_:
                gd.append(cols[0])
                raw.extend(cols[1:])
            else:
                raw.extend(cols)
        return gd + raw + list(self._table_cols_[None])

    def _feature_table(self, demo: Demonstration) -> np.ndarray:
        """All features of a demonstration, shape (n_samples, n_table_columns)."""
        parts = []
        for lab in self._table_order_:
            mp = self.mp_library_[lab]
            if lab in self.goals_:
                x = goal_distance(mp.task_state(demo), self.goals_[lab], self.sigmas_[lab])
                parts.append(x[:, None])
            parts.append(mp.feature_state(demo))
        parts.append(demo.select(self.shared_features_))
        return np.concatenate(parts, axis=1)

    # ------------------------------------------------------------------ runtime

    def _build_runtime(self) -> None:
        """Per-node index arrays into the flat observation (used by SkillRunner)."""
        offsets = {}
        o = 0
        for ch, w in self.layout_:
            offsets[ch] = (o, w)
            o += w
        self.n_observation_ = o

        def idx(selection):
            out = []
            for ch, dims in selection:
                start, w = offsets[ch]
                out.extend(start + d for d in (range(w) if dims is None else dims))
            return out

        self._runtime_ = []
        for n in range(self.graph_.n_nodes):
            if self.fast_[n] is None:
                self._runtime_.append(None)
                continue
            gd_idx, gd_goal, gd_w_rows, raw_idx = [], [], [], []
            mps = self.node_inputs_[n]
            gd_mps = [lab for lab in mps if lab in self.goals_]
            for r, lab in enumerate(gd_mps):
                mp = self.mp_library_[lab]
                ii = idx(mp.task_channels)
                gd_w_rows.extend(
                    (r, len(gd_idx) + k, -0.5 / s_) for k, s_ in enumerate(self.sigmas_[lab])
                )
                gd_idx.extend(ii)
                gd_goal.extend(self.goals_[lab])
            for lab in mps:
                raw_idx.extend(idx(self.mp_library_[lab].feature_channels))
            raw_idx.extend(idx(self.shared_features_))
            W = np.zeros((len(gd_mps), len(gd_idx)))
            for r, c, v in gd_w_rows:
                W[r, c] = v
            n_feat = len(gd_mps) + len(raw_idx)
            if n_feat != self.n_features_per_node_[n]:
                raise LearningValueError(
                    f"node {n}: runtime layout has {n_feat} features, training had "
                    f"{self.n_features_per_node_[n]}"
                )
            self._runtime_.append(
                _NodeRuntime(
                    np.asarray(gd_idx, dtype=np.intp),
                    np.asarray(gd_goal, dtype=float),
                    W,
                    np.asarray(raw_idx, dtype=np.intp),
                )
            )

    def _check_fitted(self) -> None:
        if not hasattr(self, "fast_"):
            raise NotFittedError("this Skill is not fitted; call fit(demonstrations, mp_library)")

    def observation(self, values: Mapping[str, object]) -> np.ndarray:
        """Flat observation vector from a mapping channel -> current values.

        Returns
        -------
        ndarray, shape (n_observation_,)
        """
        self._check_fitted()
        out = np.empty(self.n_observation_)
        o = 0
        for ch, w in self.layout_:
            if ch not in values:
                raise DemonstrationError(f"observation lacks channel {ch!r}")
            v = np.asarray(values[ch], dtype=float).ravel()
            if v.size != w:
                raise DemonstrationError(f"observation channel {ch!r} has {v.size} values, not {w}")
            out[o : o + w] = v
            o += w
        return out

    def observations(self, demo: Demonstration) -> np.ndarray:
        """Flat observations of every sample of a demonstration, shape (n_samples, n_obs)."""
        self._check_fitted()
        return demo.select([(ch, None) for ch, _ in self.layout_])

    def node_features(self, demo: Demonstration, node: int) -> np.ndarray:
        """Classifier inputs of ``node`` at every sample, shape (n_samples, n_features)."""
        self._check_fitted()
        return self._feature_table(demo)[:, self._columns(self.node_inputs_[node])]

    def initial_node(self) -> int:
        """The initial node at which most demonstrations started (lowest index on ties)."""
        self._check_fitted()
        starts = [w[0] for w in self.graph_.walks] or self.graph_.initial_nodes()
        vals, counts = np.unique(starts, return_counts=True)
        return int(vals[np.argmax(counts)])

    def runner(self, start_node: int | None = None) -> SkillRunner:
        """A new :class:`SkillRunner` (own buffers; one per thread)."""
        return SkillRunner(self, start_node)

    # ------------------------------------------------------------------ state

    def fitted_state(self) -> SkillState:
        """Everything the fitted skill is made of, as plain data (what a skill file stores).

        Every node's classifier is given as the numbers its decision needs
        (:class:`~learning.transitions.DecisionState`); a classifier shared by several nodes
        (the fully connected graph) is given once, later nodes refer to the first.

        Returns
        -------
        SkillState
        """
        self._check_fitted()
        nodes: list[NodeState | None] = []
        first: dict[int, int] = {}
        for n in range(self.graph_.n_nodes):
            est = self.estimators_[n]
            if self.fast_[n] is None:
                nodes.append(None)
                continue
            inputs, nf = tuple(self.node_inputs_[n]), int(self.n_features_per_node_[n])
            if id(est) in first:
                nodes.append(NodeState(inputs, nf, same_as=first[id(est)]))
                continue
            first[id(est)] = n
            nodes.append(NodeState(inputs, nf, decision_state(est)))
        return SkillState(
            params=self.get_params(),
            mp_library=self.mp_library_,
            shared_features=[(c, d) for c, d in self.shared_features_],
            layout=list(self.layout_),
            mp_order=list(self._table_order_),
            goals=dict(self.goals_),
            sigmas=dict(self.sigmas_),
            graph=self.graph_,
            nodes=nodes,
            metadata=dict(getattr(self, "metadata_", {})),
        )

    @classmethod
    def from_fitted_state(cls, state: SkillState) -> Skill:
        """The fitted skill of a :class:`SkillState` (fast path and estimators rebuilt).

        Raises
        ------
        LearningValueError, LearningTypeError
            Naming the first inconsistent field.
        """
        known = set(cls().get_params())
        params = dict(state.params)
        unknown = sorted(set(params) - known, key=str)
        if unknown:
            raise LearningValueError(f"params: unknown Skill parameter {unknown[0]!r}")
        skill = cls(**params)
        if not isinstance(state.mp_library, MPLibrary):
            raise LearningTypeError("mp_library must be an MPLibrary")
        if not isinstance(state.graph, SequenceGraph):
            raise LearningTypeError("graph must be a SequenceGraph")
        lib = state.mp_library
        skill.mp_library_ = lib
        skill.shared_features_ = _selection(list(state.shared_features), "shared_features")
        layout = []
        for entry in state.layout:
            ch, w = entry
            if not isinstance(ch, str) or isinstance(w, bool) or not isinstance(w, int) or w < 1:
                raise LearningValueError(f"layout: entry {entry!r} is not (channel, width >= 1)")
            layout.append((ch, w))
        skill.layout_ = layout
        widths = dict(layout)
        order = list(state.mp_order)
        for lab in order:
            if lab not in lib:
                raise LearningValueError(f"mp_order: MP {lab!r} is not in the MP library")
            mp = lib[lab]
            sels = (mp.task_channels if mp.goal_distance else ()) + mp.feature_channels
            for ch, dims in sels:
                if ch not in widths:
                    raise LearningValueError(f"layout: lacks channel {ch!r} of MP {lab!r}")
                if dims is not None and max(dims, default=-1) >= widths[ch]:
                    raise LearningValueError(
                        f"layout: channel {ch!r} has {widths[ch]} columns, MP {lab!r} uses "
                        f"column {max(dims)}"
                    )
        for ch, _ in skill.shared_features_:
            if ch not in widths:
                raise LearningValueError(f"layout: lacks shared channel {ch!r}")
        skill._set_table(order)
        need_goals = [lab for lab in order if lib[lab].goal_distance]
        if set(state.goals) != set(need_goals) or set(state.sigmas) != set(need_goals):
            raise LearningValueError(
                f"goals: given for MPs {sorted(state.goals, key=str)}, the skill's goal MPs "
                f"are {need_goals}"
            )
        skill.goals_, skill.sigmas_ = {}, {}
        for lab in need_goals:
            mp = lib[lab]
            n_dims = sum(widths[c] if d is None else len(d) for c, d in mp.task_channels)
            goal = np.asarray(state.goals[lab], dtype=float)
            sigma = np.asarray(state.sigmas[lab], dtype=float)
            if goal.shape != (n_dims,) or sigma.shape != (n_dims,):
                raise LearningValueError(
                    f"goals: goal/sigma of MP {lab!r} have shapes {goal.shape}/{sigma.shape}, "
                    f"the MP has {n_dims} task dimensions"
                )
            if not np.all(np.isfinite(goal)) or not np.all(np.isfinite(sigma) & (sigma > 0)):
                raise LearningValueError(
                    f"goals: goal or sigma of MP {lab!r} is not finite/positive"
                )
            skill.goals_[lab], skill.sigmas_[lab] = goal, sigma
        g = state.graph
        for lab in g.nodes:
            if lab not in order:
                raise LearningValueError(f"graph: node MP {lab!r} is not in mp_order")
        m = g.n_nodes
        for name, idx in (
            ("initial", list(g.initial)),
            ("edges", [k for e in g.edges for k in e]),
            ("walks", [k for w in g.walks for k in w]),
        ):
            if any(not 0 <= k < m for k in idx):
                raise LearningValueError(f"graph: {name} refer to nodes outside 0..{m - 1}")
        if any(len(w) == 0 for w in g.walks):
            raise LearningValueError("graph: a walk is empty")
        skill.graph_ = g
        if len(state.nodes) != m:
            raise LearningValueError(f"nodes: {len(state.nodes)} entries for a graph of {m} nodes")
        skill.node_inputs_, skill.fast_ = [], []
        skill.estimators_, skill.n_features_per_node_ = [], []
        for n, ns in enumerate(state.nodes):
            if ns is None:
                mps = tuple(dict.fromkeys([g.nodes[n], *(g.nodes[j] for j in g.successors(n))]))
                skill.node_inputs_.append(mps)
                skill.n_features_per_node_.append(len(skill._columns(mps)))
                skill.fast_.append(None)
                skill.estimators_.append(None)
                continue
            where = f"nodes[{n}]"
            for lab in ns.inputs:
                if lab not in order:
                    raise LearningValueError(f"{where}: input MP {lab!r} is not in mp_order")
            nf = len(skill._columns(ns.inputs))
            if ns.n_features != nf:
                raise LearningValueError(
                    f"{where}: declares {ns.n_features} features, its inputs give {nf}"
                )
            if ns.same_as is not None:
                j = ns.same_as
                if not (isinstance(j, int) and 0 <= j < n and skill.fast_[j] is not None):
                    raise LearningValueError(f"{where}: same_as {j!r} is not an earlier node")
                if skill.n_features_per_node_[j] != nf:
                    raise LearningValueError(
                        f"{where}: shares node {j}'s classifier, not its inputs"
                    )
                fast, est = skill.fast_[j], skill.estimators_[j]
            else:
                dec = ns.decision
                if not isinstance(dec, DecisionState):
                    raise LearningTypeError(f"{where}: decision is not a DecisionState")
                try:
                    dec.validate()
                except LearningValueError as exc:
                    raise LearningValueError(f"{where}: {exc}") from None
                if dec.n_features != nf:
                    raise LearningValueError(
                        f"{where}: classifier expects {dec.n_features} features, the node has {nf}"
                    )
                if not set(int(c) for c in dec.classes) <= set(range(m)):
                    raise LearningValueError(
                        f"{where}: classifier decides nodes outside 0..{m - 1}"
                    )
                fast, est = fast_from_state(dec), estimator_from_state(dec)
            skill.node_inputs_.append(tuple(ns.inputs))
            skill.n_features_per_node_.append(nf)
            skill.fast_.append(fast)
            skill.estimators_.append(est)
        if not isinstance(state.metadata, dict):
            raise LearningTypeError("metadata must be a dict")
        skill.metadata_ = dict(state.metadata)
        skill._build_runtime()
        return skill


# ---------------------------------------------------------------------------------------------


@dataclass(eq=False)
class NodeState:
    """One node's classifier in a :class:`SkillState`.

    Parameters
    ----------
    inputs : tuple of labels
        The MPs whose features feed the classifier.
    n_features : int
    decision : DecisionState or None
        The classifier (``None`` when ``same_as`` is given).
    same_as : int or None
        An earlier node whose classifier this node shares.
    """

    inputs: tuple
    n_features: int
    decision: DecisionState | None = None
    same_as: int | None = None


@dataclass(eq=False)
class SkillState:
    """A fitted :class:`Skill` as plain data (:meth:`Skill.fitted_state`).

    Parameters
    ----------
    params : dict
        ``Skill.get_params()``.
    mp_library : MPLibrary
    shared_features : list of (channel, dims or None)
    layout : list of (channel, width)
        Channels of the flat observation.
    mp_order : list of labels
        The MPs used, in feature-table order.
    goals, sigmas : dict label -> ndarray, shape (n_task_dims,)
    graph : SequenceGraph
    nodes : list of NodeState or None
        Per graph node; ``None`` for a node without successors.
    metadata : dict
        Free-form JSON.
    """

    params: dict
    mp_library: MPLibrary
    shared_features: list
    layout: list
    mp_order: list
    goals: dict
    sigmas: dict
    graph: SequenceGraph
    nodes: list
    metadata: dict = field(default_factory=dict)


class _NodeRuntime:
    """A node's feature computation from a flat observation, with its own buffers.

    ``buf[:k] = 1 - exp(W @ (s - g)**2)`` for the node's ``k`` goal-distance MPs (``W`` holds
    ``-0.5 / Σ_d`` of each MP's dimensions in its row: eqs. 12, 13), then
    ``buf[k:] = obs[raw_idx]``.
    """

    __slots__ = ("W", "buf", "gd", "gd_goal", "gd_idx", "k", "raw", "raw_idx", "tmp")

    def __init__(self, gd_idx, gd_goal, W, raw_idx):
        self.gd_idx, self.gd_goal, self.W, self.raw_idx = gd_idx, gd_goal, W, raw_idx
        self.k = W.shape[0]
        self.buf = np.zeros(self.k + raw_idx.size)
        self.gd = self.buf[: self.k]
        self.raw = self.buf[self.k :]
        self.tmp = np.empty(gd_idx.size)

    def copy(self) -> _NodeRuntime:
        return _NodeRuntime(self.gd_idx, self.gd_goal, self.W, self.raw_idx)

    def features(self, obs: np.ndarray) -> np.ndarray:
        """Fill and return the node's input buffer from a flat observation."""
        if self.k:
            t = self.tmp
            np.take(obs, self.gd_idx, out=t)
            np.subtract(self.gd_goal, t, out=t)
            np.multiply(t, t, out=t)
            np.dot(self.W, t, out=self.gd)
            np.expm1(self.gd, out=self.gd)
            np.negative(self.gd, out=self.gd)
        if self.raw_idx.size:
            np.take(obs, self.raw_idx, out=self.raw)
        return self.buf


class SkillRunner:
    """Holds the active node of a fitted :class:`Skill` and decides once per tick.

    Parameters
    ----------
    skill : Skill
        Fitted.
    start_node : int, optional
        Default :meth:`Skill.initial_node`.

    Attributes
    ----------
    active_node : int
    active_mp : label
    n_switches : int
    """

    def __init__(self, skill: Skill, start_node: int | None = None) -> None:
        skill._check_fitted()
        self.skill = skill
        self._nodes = list(skill.graph_.nodes)
        # own copies of the fast classifiers and buffers (thread confinement)
        self._fast: list[FastClassifier | None] = [
            None if f is None else fast_from_arrays(f.kind, f.classes, f.n_features, f.to_arrays())
            for f in skill.fast_
        ]
        self._rt = [None if r is None else r.copy() for r in skill._runtime_]
        self._n_obs = skill.n_observation_
        self.reset(start_node)

    def reset(self, start_node: int | None = None) -> None:
        """Go back to the start node (default: :meth:`Skill.initial_node`)."""
        node = self.skill.initial_node() if start_node is None else int(start_node)
        if not 0 <= node < len(self._nodes):
            raise LearningValueError(f"start_node {node} outside 0..{len(self._nodes) - 1}")
        self.active_node = node
        self.active_mp = self._nodes[node]
        self.n_switches = 0

    def step(self, features) -> object:
        """Decide the active MP for this tick.

        Parameters
        ----------
        features : ndarray, shape (n_observation,), or mapping channel -> values
            The current observation laid out as ``skill.layout_`` (a mapping is converted with
            :meth:`Skill.observation`, which allocates; pass arrays in the control thread).

        Returns
        -------
        label
            The MP active after this tick's decision.
        """
        if not isinstance(features, np.ndarray):
            features = self.skill.observation(features)
        if features.shape != (self._n_obs,):
            raise LearningValueError(
                f"observation must have shape ({self._n_obs},), got {features.shape}"
            )
        n = self.active_node
        fast = self._fast[n]
        if fast is None:
            return self.active_mp
        x = self._rt[n].features(features)
        nxt = int(fast.classes[fast.predict_one(x)])
        if nxt != n:
            self.active_node = nxt
            self.active_mp = self._nodes[nxt]
            self.n_switches += 1
        return self.active_mp

    def run(self, observations) -> list:
        """Step through rows of ``observations`` (n_steps, n_obs); the MP after every step."""
        return [self.step(np.ascontiguousarray(o)) for o in np.asarray(observations, dtype=float)]
