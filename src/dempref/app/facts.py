"""What the app knows of a domain: the facts its class declares.

A domain declares how a person demonstrates on it (``teleoperation``), how fast
its features are computed (``speed``) and how its features read in words
(``phrases``) as attributes of its class (:class:`~dempref.domains.Domain`).
The app reads them here, without making the domain, with the domains it offers and
their tuned default cost of a question.
"""

from __future__ import annotations

from dempref.domains import Domain, domain_class, names
from dempref.errors import DependencyNotInstalled

UPLOAD_PREFIX = "upload:"
"""Sessions on an uploaded trajectory set name their domain ``upload:<set id>``."""


def domain_facts(name: str) -> type[Domain]:
    """The class of the app's domain ``name``, whose attributes are the domain's facts.

    An uploaded trajectory set (or any name no domain is registered under), and a
    domain whose optional dependencies are not installed, get the base class and
    its defaults: no teleoperation, slow, generic phrases.
    """
    if name.startswith(UPLOAD_PREFIX) or name not in names():
        return Domain
    try:
        return domain_class(name)
    except DependencyNotInstalled:
        return Domain


def default_costs(reward: str = "linear") -> dict[str, float]:
    """The tuned default cost of a question of every offered domain that declares one with
    ``reward`` (:attr:`dempref.domains.base.Presentation.default_cost`).

    The linear epsilons (bits, constant cost) are the "app default" column of `dempref
    experiment app-cost` (docs/results/app-cost/report.md): simulated sessions that follow
    the app's flow (a demonstration, then up to 20 weak questions, beta = 1, the app's
    sets); the largest cost at which the median tuning session reaches 0.9 of the limit's
    alignment, where that holds on other (test) users, else the previous cost (Tosser and
    Fetch keep the one `stopping-constant --beta 1` tuned without a demonstration). The GP
    ones are the same tuning with the GP reward: `dempref experiment stopping-constant
    --beta 1 --reward gp --domains lds,driver,lunar_lander,tosser,fetch`
    (docs/results/stopping-constant-beta1-gp/report.md). Re-running an experiment updates
    the domains' numbers and nothing else.
    """
    found = {name: domain_facts(name).presentation.cost(reward) for name in offered_domains()}
    return {name: cost for name, cost in found.items() if cost is not None}


def cost_is_tuned(domain: str, reward: str = "linear") -> bool:
    """Whether ``domain`` declares a tuned default cost with ``reward`` (an uploaded set,
    and a domain that declares none, start with no cost: the app says so)."""
    return domain_facts(domain).presentation.cost(reward) is not None


def default_cost(domain: str, reward: str = "linear") -> float:
    """The default cost of a question of a session on ``domain`` with ``reward``: the one
    its class declares, else 0 (an uploaded set, or a domain not tuned:
    :func:`cost_is_tuned`)."""
    cost = domain_facts(domain).presentation.cost(reward)
    return 0.0 if cost is None else cost


def offered_domains() -> tuple[str, ...]:
    """The registered domains a server offers by default (not the test variants)."""
    return tuple(n for n in names() if not n.endswith("_test"))
