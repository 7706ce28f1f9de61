"""Simulation domains: ``dempref.domains.make(name)`` returns one by name.

Domains are imported lazily, so that ``import dempref`` needs neither MuJoCo
nor Box2D; each factory imports its module on first use. Each domain's
dynamics, features and constants are written out in ``docs/domains.md``.
"""

from __future__ import annotations

import importlib
import threading
from collections.abc import Callable
from typing import Any

from dempref.domains.base import Domain, Trajectory, domain_class, make, names, register

_IMPORTING = threading.RLock()
"""One domain module imported at a time: a thread that meets a module another thread is
importing (and may fail to, e.g. without its simulator) would see it half made."""


def _lazy(module: str, cls: str) -> Callable[..., Domain]:
    def domain_class() -> type[Domain]:
        with _IMPORTING:
            return getattr(importlib.import_module(f"dempref.domains.{module}"), cls)

    def factory(**kwargs: Any) -> Domain:
        return domain_class()(**kwargs)

    factory.domain_class = domain_class  # type: ignore[attr-defined]  # read by domain_class()
    return factory


register("lds", _lazy("lds", "LDS"))
register("driver", _lazy("driver", "Driver"))
register("lunar_lander", _lazy("lunar_lander", "LunarLander"))
register("tosser", _lazy("tosser", "Tosser"))
register("fetch", _lazy("fetch", "Fetch"))
register("fetch_test", _lazy("fetch", "FetchTest"))

__all__ = ["Domain", "Trajectory", "domain_class", "make", "names", "register"]
