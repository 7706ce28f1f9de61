"""Reward models: what a learner learns, as one value it is given.

A reward model is a plain description (:class:`~dempref.rewards.base.Reward`) that a
learner binds to its query source (:class:`~dempref.rewards.base.BoundReward`): the
bound reward maps trajectory features to the belief's inputs, makes the prior belief,
and says what its samples mean for the person's linear weights. What a reward can take
(learned human-model parameters, demonstration likelihoods, costs, batch methods, a
continuous query search) is declared on its class, so callers ask the reward instead of
branching on its name.

Modules:

- :mod:`dempref.rewards.base`: the protocol, and :func:`~dempref.rewards.base.make_belief`,
  the one place a belief is built from a reward, a choice model and demonstrations;
- :mod:`dempref.rewards.linear`: :class:`~dempref.rewards.linear.LinearReward`,
  ``w . Phi`` on the unit ball (the default);
- :mod:`dempref.rewards.gp`: :class:`~dempref.rewards.gp.GPReward`, a Gaussian-process reward.

:data:`REWARDS` is the registry by name, a :class:`~dempref.util.registry.Registry` like
every other extension point's. It is live (:func:`register_reward` adds a
model that every front end then accepts) and cheap to import: a model's module is
imported when the model is first looked up, so ``dempref --help`` lists the names
without loading numpy.
"""

from __future__ import annotations

import warnings
from typing import TYPE_CHECKING, Any

from dempref.util.registry import Lazy, Registry

if TYPE_CHECKING:
    from dempref.rewards.base import Reward

DEFAULT_REWARD = "linear"
"""The reward a learner learns unless told otherwise."""


def _check_reward(name: str, entry: Any) -> None:
    if not (isinstance(entry, type) and all(hasattr(entry, a) for a in ("bind", "from_spec"))):
        from dempref.errors import InputError

        raise InputError(
            f"reward model {name!r} must be a class with `bind` and `from_spec` (see "
            f"dempref.rewards.base.Reward); got {entry!r}."
        )


REWARDS: Registry[type[Reward]] = Registry(
    "reward model", argument="reward", group="dempref.rewards", check=_check_reward
)
"""The reward models by name: ``"linear"``, ``w . Phi`` on the unit ball
(:class:`~dempref.rewards.linear.LinearReward`), and ``"gp"``, a Gaussian process over
the features (:class:`~dempref.rewards.gp.GPReward`); a plugin adds one through the entry-point
group ``dempref.rewards``."""
REWARDS.register("linear", Lazy("dempref.rewards.linear:LinearReward"))
REWARDS.register("gp", Lazy("dempref.rewards.gp.reward:GPReward"))


def register_reward(name: str, reward: type[Reward] | str) -> None:
    """Register (or replace) reward model ``name`` in :data:`REWARDS`: a class, or its
    place as ``"module:Class"``, imported when the model is first looked up."""
    REWARDS.register(name, Lazy(reward) if isinstance(reward, str) else reward, replace=True)


def reward_class(name: str) -> type[Reward]:
    """The reward class registered as ``name``.

    Raises:
        InputError: no reward model has that name.
    """
    if not isinstance(name, str) or name not in REWARDS:
        from dempref.errors import InputError

        raise InputError(
            f"`reward` must be one of {', '.join(repr(n) for n in REWARDS)}; got {name!r}."
        )
    return REWARDS[name]


def as_reward(given: Any, *, where: str = "reward") -> Reward:
    """A reward model from what a public entry point was given: a reward object as is, a
    registered name with its class's defaults, or ``None``, the deprecated spelling of
    the linear reward (a :class:`DeprecationWarning`); ``where`` names the argument.

    Raises:
        InputError: an unknown name.
        InputTypeError: ``given`` is none of these.
    """
    if given is None:
        warnings.warn(
            f"`{where}=None` for the linear reward is deprecated and will be refused in the "
            f"next release; pass {where}=LinearReward() (dempref.rewards.linear) or "
            f"{where}='linear'.",
            DeprecationWarning,
            stacklevel=3,
        )
        given = DEFAULT_REWARD
    if isinstance(given, str):
        return reward_class(given)()
    if not all(hasattr(given, attribute) for attribute in ("bind", "name", "describe")):
        from dempref.errors import InputTypeError

        raise InputTypeError(
            f"`{where}` must be a reward model (dempref.rewards.linear.LinearReward(), "
            "dempref.rewards.gp.GPReward(), ...) or one of the names "
            f"{', '.join(map(repr, REWARDS))}; "
            f"got {type(given).__name__} {given!r}."
        )
    return given


__all__ = [
    "DEFAULT_REWARD",
    "REWARDS",
    "as_reward",
    "register_reward",
    "reward_class",
]
