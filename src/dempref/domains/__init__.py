"""Simulation domains: ``dempref.domains.make(name)`` returns one by name.

Domains are imported lazily, so that ``import dempref`` needs neither MuJoCo
nor Box2D; each factory imports its module on first use. Each domain's
dynamics, features and constants are written out in ``docs/domains.md``.

``make(name, features="paper")`` returns the variant with the feature map of the
authors' published code, for the domains where it differs from ours (Driver,
Lunar Lander and Fetch as in their demonstrations experiments, LDS as in their
query-comparison experiments); the variants live in the ``paper_*`` modules.
"""

from __future__ import annotations

import importlib
import threading
from collections.abc import Callable
from typing import Any

from dempref.domains.base import (
    FEATURE_MAPS,
    AuthorsDemo,
    Domain,
    Trajectory,
    domain_class,
    domain_key,
    feature_maps,
    make,
    names,
    register,
    resolve_key,
    split_key,
)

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

register("lds", _lazy("paper_lds", "PaperLDS"), features="paper")
register("driver", _lazy("paper_driver", "PaperDriver"), features="paper")
register("lunar_lander", _lazy("paper_lunar_lander", "PaperLunarLander"), features="paper")
register("fetch", _lazy("paper_fetch", "PaperFetch"), features="paper")

__all__ = [
    "FEATURE_MAPS",
    "AuthorsDemo",
    "Domain",
    "Trajectory",
    "domain_class",
    "domain_key",
    "feature_maps",
    "make",
    "names",
    "register",
    "resolve_key",
    "split_key",
]
