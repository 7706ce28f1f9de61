"""dempref: learn what a person wants a robot to do from demonstrations and easy
preference questions (DemPref).

The names a user needs first are importable from ``dempref`` itself::

    from dempref import Learner, QuerySet, SimulatedUser, Weak

Each is imported from its module on first use (PEP 562), so ``import dempref`` loads
neither NumPy nor a simulator, and ``dempref --help`` stays fast. The modules are the
reference: ``dempref.Learner`` is :class:`dempref.learner.Learner`, and so on.
``dempref.__version__`` is the installed distribution's version (read on first use).
"""

import importlib as _importlib

from dempref import _moved

_moved.install()  # old module paths still import, with a warning

TYPE_CHECKING = False  # `typing` alone would add milliseconds; checkers know the name
if TYPE_CHECKING:  # what static checkers and editors see; nothing is imported at run time
    from dempref.core.belief import Belief, SamplerSettings
    from dempref.core.choice import ABOUT_EQUAL, Ranking, Strict, StrictHinge, Weak
    from dempref.core.metrics import alignment, kendall_tau, normalized_regret
    from dempref.core.stopping import ConstantCost, InterpretabilityCost
    from dempref.domains import Domain, make
    from dempref.errors import DemprefError, InputError
    from dempref.learner import History, Learner, make_learner
    from dempref.learner_spec import LearnerSpec
    from dempref.queries.sets import QuerySet
    from dempref.rewards.gp import GPReward
    from dempref.simulation import SimulationConfig, SimulationResult, simulate
    from dempref.users import RewardUser, SimulatedUser

_EXPORTS: dict[str, str] = {
    # the learner and its specification
    "Learner": "dempref.learner",
    "History": "dempref.learner",
    "LearnerSpec": "dempref.learner_spec",
    "make_learner": "dempref.learner",
    # what it learns from
    "QuerySet": "dempref.queries.sets",
    "make": "dempref.domains",
    "Domain": "dempref.domains",
    # the person's choices, the belief, costs
    "Strict": "dempref.core.choice",
    "Weak": "dempref.core.choice",
    "Ranking": "dempref.core.choice",
    "StrictHinge": "dempref.core.choice",
    "ABOUT_EQUAL": "dempref.core.choice",
    "Belief": "dempref.core.belief",
    "SamplerSettings": "dempref.core.belief",
    "GPReward": "dempref.rewards.gp",
    "ConstantCost": "dempref.core.stopping",
    "InterpretabilityCost": "dempref.core.stopping",
    # simulated people and runs
    "SimulatedUser": "dempref.users",
    "RewardUser": "dempref.users",
    "simulate": "dempref.simulation",
    "SimulationConfig": "dempref.simulation",
    "SimulationResult": "dempref.simulation",
    # measures and errors
    "alignment": "dempref.core.metrics",
    "kendall_tau": "dempref.core.metrics",
    "normalized_regret": "dempref.core.metrics",
    "DemprefError": "dempref.errors",
    "InputError": "dempref.errors",
}

__all__ = [  # the keys of _EXPORTS, written out for readers and linters (a test checks)
    "__version__",
    "Learner",
    "History",
    "LearnerSpec",
    "make_learner",
    "QuerySet",
    "make",
    "Domain",
    "Strict",
    "Weak",
    "Ranking",
    "StrictHinge",
    "ABOUT_EQUAL",
    "Belief",
    "SamplerSettings",
    "GPReward",
    "ConstantCost",
    "InterpretabilityCost",
    "SimulatedUser",
    "RewardUser",
    "simulate",
    "SimulationConfig",
    "SimulationResult",
    "alignment",
    "kendall_tau",
    "normalized_regret",
    "DemprefError",
    "InputError",
]

_FALLBACK_VERSION = "0+unknown"
"""``__version__`` of a source tree whose distribution is not installed (PEP 440 valid)."""


def _version() -> str:
    import importlib.metadata  # tens of milliseconds: only when the version is asked for

    try:
        return importlib.metadata.version("dempref")
    except importlib.metadata.PackageNotFoundError:
        return _FALLBACK_VERSION


def __getattr__(name: str) -> object:
    if name == "__version__":
        value: object = _version()
    elif name in _EXPORTS:
        value = getattr(_importlib.import_module(_EXPORTS[name]), name)
    else:
        raise AttributeError(f"module 'dempref' has no attribute {name!r}{_hint(name)}")
    globals()[name] = value  # the next access is a plain lookup
    return value


def _hint(name: str) -> str:
    """What to do instead, for the message of an unknown attribute."""
    import importlib.util

    if name.isidentifier() and not name.startswith("_"):
        if importlib.util.find_spec(f"{__name__}.{name}") is not None:
            return f": it is a module not imported yet; `import dempref.{name}` first"
    return (
        ": the names it exports are listed in dempref.__all__; import any other name "
        "from its module (`from dempref.core.belief import BeliefSamples`)"
    )


def __dir__() -> list[str]:
    imported = {n for n, v in globals().items() if isinstance(v, type(_importlib))}
    return sorted({*__all__, *(n for n in imported if not n.startswith("_"))})
