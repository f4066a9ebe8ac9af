"""Write the ``learning.skill`` v1 reference files used by ``test_learning_io_v1.py``.

Run ONCE with the v1 writer (commit 0adfb95 of ``learning/io.py``, scikit-learn 1.9.1,
numpy 2.4.6); the files it produced are committed next to this script and must not be
regenerated with a newer writer (they are the v1 compatibility fixture)::

    PYTHONPATH=. python tests/learning/data/make_v1_skills.py

Writes, in this folder:

* ``skill_v1_<name>.npz`` — one small fitted skill per configuration in :data:`CONFIGS`;
* ``skill_v1_expected.npz`` — per configuration, the decisions the skill made when it was
  written: ``<name>/run`` (the runner's MP after every row of :func:`probe_observations`) and
  ``<name>/node<n>`` (``estimators_[n].predict`` on :func:`probe_features`).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from learning.io import save_skill
from learning.skill import Skill
from learning.synthetic import position_library, sequence_demonstration

HERE = Path(__file__).resolve().parent
GOALS = {0: [0.0, 0.0, 0.0], 1: [1.0, 0.0, 0.5], 2: [1.0, 1.0, 0.0], 3: [0.0, 1.0, 0.5]}

# name -> Skill parameters: every v1 estimator state shape (SVC; Pipeline of StandardScaler +
# LogisticRegression; the package's kernel model; GMMClassifier's list of GaussianMixture, shared
# by every node of the full graph). ~20 KB each, mostly zip entry overhead.
CONFIGS = {
    "svm": {"classifier": "svm"},
    "lr_std": {"classifier": "lr", "standardize": True},
    "ivm": {"classifier": "ivm", "classifier_params": {"max_imports": 8}},
    "gmm_full": {"classifier": "gmm", "graph": "full"},
}


def demos():
    """Four demonstrations of 0 1 2 3 / 0 1 3 2 at 40 Hz (seeded)."""
    rng = np.random.default_rng(0)
    return [
        sequence_demonstration(
            [0, 1, 2, 3] if d % 2 else [0, 1, 3, 2], GOALS, rng, rate=40.0, noise=0.002
        )
        for d in range(4)
    ]


def probe_observations() -> np.ndarray:
    """Flat observations (position, 3-D) along a path through all goals, shape (400, 3)."""
    rng = np.random.default_rng(1)
    pts = np.array([GOALS[k] for k in (0, 1, 3, 2, 0)], dtype=float) + [1.0, 1.0, 1.0]
    pts[1:] -= 1.0
    t = np.linspace(0, 1, 100, endpoint=False)
    path = np.concatenate([a + (b - a) * t[:, None] for a, b in zip(pts[:-1], pts[1:], strict=True)])
    return path + rng.normal(0, 0.01, path.shape)


def probe_features(n_features: int, node: int) -> np.ndarray:
    """Random classifier inputs in [0, 1], shape (500, n_features) (seeded by node)."""
    return np.random.default_rng(100 + node).uniform(0, 1, (500, n_features))


def main() -> None:
    ds, lib = demos(), position_library([0, 1, 2, 3])
    expected = {}
    for name, params in CONFIGS.items():
        skill = Skill(max_samples_per_node=40, **params).fit(ds, lib)
        path = save_skill(skill, HERE / f"skill_v1_{name}.npz")
        expected[f"{name}/run"] = np.asarray(skill.runner().run(probe_observations()))
        for n, est in enumerate(skill.estimators_):
            if est is not None:
                X = probe_features(skill.n_features_per_node_[n], n)
                expected[f"{name}/node{n}"] = np.asarray(est.predict(X))
        print(f"{path.name}: {path.stat().st_size} bytes")
    np.savez_compressed(HERE / "skill_v1_expected.npz", **expected)


if __name__ == "__main__":
    main()
