"""What the app knows of a domain: the facts its class declares.

A domain declares how a person demonstrates on it (``teleoperation``), how fast
its features are computed (``speed``) and how its features read in words
(``phrases``) as attributes of its class (:class:`~dempref.domains.Domain`).
The app reads them here, without making the domain.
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
