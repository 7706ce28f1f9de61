"""Module paths of earlier releases, kept for one release.

Importing ``dempref.choice`` (say) warns that it moved and gives the module at its new
path, ``dempref.core.choice``: the same module object, not a copy.
"""

import importlib
import importlib.machinery
import sys
import warnings

MOVED: dict[str, str] = {
    "dempref._checks": "dempref.util._checks",
    "dempref._kernels_numba": "dempref.core._kernels_numba",
    "dempref.acquisition": "dempref.core.acquisition",
    "dempref.archives": "dempref.util.archives",
    "dempref.authors": "dempref.queries.authors",
    "dempref.batch": "dempref.queries.batch",
    "dempref.belief": "dempref.core.belief",
    "dempref.choice": "dempref.core.choice",
    "dempref.cli._ranges": "dempref.ranges",
    "dempref.continuous": "dempref.queries.continuous",
    "dempref.diagnostics": "dempref.util.diagnostics",
    "dempref.files": "dempref.util.files",
    "dempref.generation": "dempref.queries.generation",
    "dempref.gp": "dempref.rewards.gp",
    "dempref.gp.bench": "dempref.bench.gp",
    "dempref.irl": "dempref.core.irl",
    "dempref.kernels": "dempref.core.kernels",
    "dempref.media": "dempref.util.media",
    "dempref.metrics": "dempref.core.metrics",
    "dempref.naive": "dempref.bench.naive",
    "dempref.objective": "dempref.core.objective",
    "dempref.optimize": "dempref.domains.optimize",
    "dempref.parallel": "dempref.util.parallel",
    "dempref.policies": "dempref.domains.policies",
    "dempref.registry": "dempref.util.registry",
    "dempref.search": "dempref.core.search",
    "dempref.seeding": "dempref.util.seeding",
    "dempref.stopping": "dempref.core.stopping",
    "dempref.strategies": "dempref.core.strategies",
    "dempref.tradeoffs": "dempref.core.tradeoffs",
    "dempref.trajopt": "dempref.domains.trajopt",
    "dempref.tuples": "dempref.queries.tuples",
}
"""Each old module path and where the module lives now (a package's modules follow it)."""


def new_name(name: str) -> str | None:
    """Where the module once named ``name`` lives now, or ``None`` if it did not move."""
    for old in sorted(MOVED, key=len, reverse=True):
        if name == old or name.startswith(old + "."):
            return MOVED[old] + name[len(old) :]
    return None


class _Moved:
    """A finder and loader of the old paths (``importlib.abc``'s protocol, without the
    import of that module): first on ``sys.meta_path``, before the file system could load
    a second copy of a module under its old name."""

    def find_spec(
        self, name: str, path: object = None, target: object = None
    ) -> importlib.machinery.ModuleSpec | None:
        if not name.startswith("dempref.") or new_name(name) is None:
            return None
        return importlib.machinery.ModuleSpec(name, self)

    def create_module(self, spec: importlib.machinery.ModuleSpec) -> object:
        new = new_name(spec.name)
        warnings.warn(
            f"`{spec.name}` moved to `{new}`; import it from there "
            "(the old path goes in the next release).",
            DeprecationWarning,
            stacklevel=2,
        )
        return importlib.import_module(new)

    def exec_module(self, module: object) -> None:
        """Nothing to run: :meth:`create_module` gave the module at its new path."""


def install() -> None:
    """Put the finder first on ``sys.meta_path`` (once)."""
    if not any(isinstance(f, _Moved) for f in sys.meta_path):
        sys.meta_path.insert(0, _Moved())
