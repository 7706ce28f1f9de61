"""Live registries of the extension points: choice models, acquisitions, rewards, domains,
batch methods.

A :class:`Registry` maps names to what they name. It is *live*: everything that
checks a name (a :class:`~dempref.learner_spec.LearnerSpec`, the command line, the
app's session settings) asks the registry when it checks, so an entry registered
after import is accepted everywhere at once::

    from dempref.core.choice import CHOICE_MODELS
    CHOICE_MODELS.register("toy", ToyModel)

A package adds entries without editing dempref by declaring entry points in the
registry's group (``dempref.choice_models``, ``dempref.acquisitions``,
``dempref.rewards``, ``dempref.domains``, ``dempref.batch_methods``), e.g. in its
``pyproject.toml``::

    [project.entry-points."dempref.choice_models"]
    toy = "toy_package:ToyModel"

The entry point's name is the registered name and its object the entry. Entry
points are loaded on the first lookup of a registry (not on import), and one that
fails to load is reported by :class:`PluginError` naming it. An entry may also be
registered as ``"module:attribute"`` text (:class:`Lazy`): its module is imported when
the entry is first looked up, so listing a registry's names stays cheap.

A registry reads like a read-only mapping (``name in registry``, ``registry[name]``,
iteration over names in registration order), so code written against the former
dictionaries keeps working.
"""

from __future__ import annotations

import importlib
import threading
from collections.abc import Callable, Iterator, Mapping, Sequence
from dataclasses import dataclass
from importlib import metadata
from typing import Any, Generic, TypeVar

from dempref.errors import DemprefError, InputError

T = TypeVar("T")

GROUP_PREFIX = "dempref."
"""Every registry's entry-point group starts with this."""


class PluginError(DemprefError, ImportError):
    """An entry point of a dempref group could not be loaded or registered."""


@dataclass(frozen=True)
class Lazy:
    """An entry named by its place, ``"module:attribute"``, imported on first lookup."""

    where: str

    def __post_init__(self) -> None:
        module, colon, attribute = self.where.partition(":")
        if not (module and colon and attribute):
            raise InputError(f"a lazy entry is 'module:attribute'; got {self.where!r}.")

    def load(self) -> Any:
        """The object at :attr:`where` (importing its module)."""
        module, _, attribute = self.where.partition(":")
        return getattr(importlib.import_module(module), attribute)


class Registry(Mapping[str, T], Generic[T]):
    """Named entries of one extension point, with plugins from entry points.

    Args:
        kind: what an entry is, in words, for messages (``"choice model"``).
        argument: the argument that names an entry, for messages (``"choice"``).
        group: the entry-point group of plugins (``"dempref.choice_models"``).
        check: called with ``(name, entry)`` before an entry is registered; raises
            :class:`~dempref.errors.InputError` for an entry that is not one.
    """

    def __init__(
        self,
        kind: str,
        *,
        argument: str,
        group: str,
        check: Callable[[str, Any], None] | None = None,
    ) -> None:
        if not group.startswith(GROUP_PREFIX):
            raise ValueError(f"`group` must start with {GROUP_PREFIX!r}; got {group!r}.")
        self.kind = kind
        self.argument = argument
        self.group = group
        self._check = check
        self._entries: dict[str, T] = {}
        self._plugins_loaded = False
        self._loading = False
        self._lock = threading.RLock()

    def __repr__(self) -> str:
        return f"Registry({self.kind!r}, group={self.group!r}, names={list(self._entries)})"

    # ----- registering ---------------------------------------------------------------------
    def register(self, name: str, entry: T, *, replace: bool = False) -> T:
        """Register ``entry`` under ``name`` and return it.

        Raises:
            InputError: ``name`` is not a non-empty string, is taken (unless
                ``replace``), or the entry fails the registry's check.
        """
        if not isinstance(name, str) or not name:
            raise InputError(f"a {self.kind}'s name must be a non-empty string; got {name!r}.")
        if self._check is not None and not isinstance(entry, Lazy):
            self._check(name, entry)  # a lazy entry is checked when it is loaded
        with self._lock:
            if name in self._entries and not replace:
                raise InputError(
                    f"a {self.kind} named {name!r} is registered already; pick another name, "
                    "or pass replace=True to replace it."
                )
            self._entries[name] = entry
        return entry

    def unregister(self, name: str) -> None:
        """Forget the entry ``name`` (a plugin's tests clean up with it)."""
        with self._lock:
            if self._entries.pop(name, None) is None:
                raise InputError(f"no {self.kind} named {name!r} is registered.")

    # ----- plugins -------------------------------------------------------------------------
    def load_plugins(self) -> None:
        """Register the entry points of :attr:`group` (once; every lookup calls this).

        Raises:
            PluginError: an entry point fails to load, or its object is no entry.
        """
        if self._plugins_loaded:
            return
        # Another thread waits here until the plugins are in; the loading thread itself
        # (a plugin whose import looks a name up) passes, and sees the entries so far.
        with self._lock:
            if self._plugins_loaded or self._loading:
                return
            self._loading = True
            try:
                self._load_entry_points()
            finally:
                self._loading = False
            self._plugins_loaded = True  # not after a failure: the next lookup says it again

    def _load_entry_points(self) -> None:
        for point in metadata.entry_points(group=self.group):
            try:
                entry = point.load()
            except Exception as exc:
                raise PluginError(
                    f"the {self.kind} plugin {point.name!r} (entry point {point.value!r} of "
                    f"group {self.group!r}) failed to load: {type(exc).__name__}: {exc}. Fix "
                    "or uninstall the package that declares it."
                ) from exc
            if self._entries.get(point.name) is entry:
                continue  # its module registered it on import (or a caller did before)
            try:
                self.register(point.name, entry)
            except InputError as exc:
                raise PluginError(
                    f"the {self.kind} plugin {point.name!r} (entry point {point.value!r} of "
                    f"group {self.group!r}) is not a {self.kind}: {exc}"
                ) from exc

    # ----- looking up ----------------------------------------------------------------------
    def names(self) -> tuple[str, ...]:
        """The registered names, in registration order (plugins last)."""
        self.load_plugins()
        with self._lock:
            return tuple(self._entries)

    def get(self, name: str, default: Any = None) -> Any:  # type: ignore[override]
        """The entry ``name``, or ``default`` (a mapping's ``get``; see :meth:`lookup`)."""
        self.load_plugins()
        return self._resolve(name) if name in self._entries else default

    def lookup(self, name: str) -> T:
        """The entry ``name``.

        Raises:
            InputError: no entry has that name; the message lists the known names.
        """
        self.check_name(name)
        return self._resolve(name)

    def _resolve(self, name: str) -> T:
        entry = self._entries[name]
        if isinstance(entry, Lazy):
            loaded = entry.load()
            if self._check is not None:
                self._check(name, loaded)
            with self._lock:
                self._entries[name] = loaded
            return loaded
        return entry

    def check_name(self, name: Any) -> str:
        """Return ``name`` after checking an entry has it.

        Raises:
            InputError: naming :attr:`argument`, what came and the known names.
        """
        self.load_plugins()
        if not isinstance(name, str) or name not in self._entries:
            listed = ", ".join(repr(n) for n in self._entries)
            raise InputError(f"`{self.argument}` must be one of {listed}; got {name!r}.")
        return name

    def __getitem__(self, name: str) -> T:
        self.load_plugins()
        if name not in self._entries:
            raise KeyError(name)
        return self._resolve(name)

    def __contains__(self, name: object) -> bool:
        self.load_plugins()
        return name in self._entries

    def __iter__(self) -> Iterator[str]:
        return iter(self.names())

    def __len__(self) -> int:
        return len(self.names())


class LiveNames(Sequence[str]):
    """A tuple-like view of names computed when read (e.g. a registry's names and more).

    ``name in view``, iteration, ``len`` and ``sorted(view)`` read ``names()`` each time,
    so the view always holds what is registered now.
    """

    def __init__(self, names: Callable[[], tuple[str, ...]]) -> None:
        self._names = names

    def __repr__(self) -> str:
        return repr(self._names())

    def __getitem__(self, index: Any) -> Any:
        return self._names()[index]

    def __len__(self) -> int:
        return len(self._names())

    def __iter__(self) -> Iterator[str]:
        return iter(self._names())

    def __contains__(self, name: object) -> bool:
        return name in self._names()

    def __eq__(self, other: object) -> bool:
        return tuple(self) == (tuple(other) if isinstance(other, Sequence) else other)

    __hash__ = None  # type: ignore[assignment]  # it changes
