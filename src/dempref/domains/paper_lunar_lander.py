"""Lunar Lander with the feature map of the authors' demonstrations experiment
(``features="paper"``)."""

from __future__ import annotations

from typing import Any

import numpy as np

from dempref.domains.base import AuthorsDemo
from dempref.domains.gym_adapter import GymDomain
from dempref.domains.lunar_lander import ENV_ID, ENV_KWARGS, FEATURE_NAMES, LunarLander

PAPER_SEED = 77  # the authors' reset seed
DEMO_RESTARTS = 100  # random starts of the authors' demonstration search


def paper_lander_features(observations: np.ndarray, actions: np.ndarray) -> np.ndarray:
    r"""The authors' lander features ``(4,)`` of observations ``(n_states, 8)``, unscaled.

    With ``r = \sqrt{o_0^2 + o_1^2}`` and ``s = \sqrt{o_2^2 + o_3^2}``, means over all
    the states (the one at reset included): pad distance ``-15 e^{-r}``, angle
    ``15 e^{-|o_4|}``, velocity ``-10 e^{-s}`` with the state at reset counted as 0
    (their code meant to skip the first fifth of the states, but its test compared
    the state's index with a fifth of 1), and final distance ``-30 e^{-r}`` of the
    last state.
    """
    distance = np.hypot(observations[:, 0], observations[:, 1])
    velocity = -10.0 * np.exp(-np.hypot(observations[:, 2], observations[:, 3]))
    velocity[0] = 0.0
    return np.array(
        [
            np.mean(-15.0 * np.exp(-distance)),
            np.mean(15.0 * np.exp(-np.abs(observations[:, 4]))),
            np.mean(velocity),
            -30.0 * np.exp(-distance[-1]),
        ]
    )


class PaperLunarLander(LunarLander):
    r"""Lunar Lander with the authors' unscaled features and reset seed.

    ## Description
    Gymnasium's ``LunarLander-v3`` with ``continuous=True`` (as
    :class:`~dempref.domains.lunar_lander.LunarLander`), reset with seed 77 at every
    rollout, at most 150 steps, stopping when the episode ends. The authors ran gym
    0.10's ``LunarLanderContinuous-v2`` with the same seed: the physics constants are
    the same, but Gymnasium seeds another random generator, so seed 77 gives another
    terrain, initial push and engine dispersion than theirs.

    ## Parameters
    20 values: 10 chunks of ``(main, lateral)`` in ``[-1, 1]``, each held 15 steps.

    ## Features
    ``d = 4``, unscaled (see :func:`paper_lander_features`): means over the states
    of ``-15 exp(-‖(o0, o1)‖)`` and ``15 exp(-|o4|)``, the mean of
    ``-10 exp(-‖(o2, o3)‖)`` with the state at reset counted as 0, and
    ``-30 exp(-‖(o0, o1)‖)`` of the last state.

    Args:
        seed: reset seed used at every reset (the authors': 77).

    ## Version
    * v1: the feature map of the authors' demonstrations experiment.
    """

    feature_map = "paper"
    authors_queries = "random"
    authors_demos = "independent"
    authors_demo_note = (
        "Lunar Lander: the authors' open-loop search under the true weights (L-BFGS-B "
        "with finite differences from 100 uniform random starts), redone for every "
        "demonstration, so L demonstrations differ."
    )

    def __init__(self, *, seed: int = PAPER_SEED) -> None:
        GymDomain.__init__(
            self,
            ENV_ID,
            paper_lander_features,
            FEATURE_NAMES,
            horizon=LunarLander.horizon,
            n_chunks=LunarLander.n_chunks,
            seed=seed,
            env_kwargs=ENV_KWARGS,
            name=LunarLander.name,
            dt=LunarLander.dt,
        )

    def authors_demonstration(
        self, weights: Any, *, rng: Any = None, n_restarts: int = DEMO_RESTARTS
    ) -> AuthorsDemo:
        """The authors' demonstration search (:func:`dempref.domains.trajopt.restarted_lbfgsb`
        with ``n_restarts`` random starts drawn from ``rng``)."""
        from dempref.domains.trajopt import restarted_lbfgsb

        # The features read only the observations, which depend on the actions as cast
        # to float32: the search may skip the rollouts of steps lost in that cast.
        found = restarted_lbfgsb(
            self, weights, n_restarts=n_restarts, rng=rng, same_if_cast_to=self.action_dtype
        )
        return AuthorsDemo(found.features, self.rollout(found.params))
