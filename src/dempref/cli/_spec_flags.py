"""The flags of a :class:`~dempref.learner_spec.LearnerSpec`, made from its fields.

Every field of the spec has a row of :data:`dempref.learner_fields.FIELD_INFO`: its help
text, its flag, the range or registry its value comes from, its former flags. The
commands that take a learner's settings call :func:`add_spec_arguments` with the parts of
the learner they use, and read them back with :func:`spec_settings` or
:func:`spec_from_args`; a field added to the spec is offered by all of them with no edit
here. A flag left out keeps the spec's default (it is never passed on), so a command
given the same flags builds the same spec as before.

A former flag (``--query`` for ``--choice``) still works for one release and says so in
one line on stderr (:func:`add_deprecated_alias`). A setting the spec refuses is
reported with the flags' names (:func:`as_flags`): ``--samples must be a multiple of
--chains``.
"""

from __future__ import annotations

import argparse
import re
import sys
from collections.abc import Callable, Collection, Iterable, Mapping, Sequence
from typing import TYPE_CHECKING, Any

from dempref.cli._names import CHOICES
from dempref.errors import InputError
from dempref.learner_fields import FIELD_INFO, GROUPS, FieldInfo, flag_of
from dempref.ranges import ranged

if TYPE_CHECKING:
    from dempref.learner_spec import LearnerSpec

__all__ = [
    "add_deprecated_alias",
    "add_spec_arguments",
    "as_flags",
    "spec_from_args",
    "spec_settings",
]

_FIELDS_KEY = "_spec_fields"
"""Where the namespace holds the fields its parser offers."""


def _names_of(
    names: Iterable[str] | None, groups: Iterable[str] | None, fields: Mapping[str, FieldInfo]
) -> list[str]:
    if names is None and groups is None:
        return list(fields)
    chosen = set(names or ())
    unknown = chosen - set(fields)
    if unknown:
        raise KeyError(f"not fields of the spec: {sorted(unknown)}")
    wanted = set(groups or ())
    return [n for n, info in fields.items() if n in chosen or info.group in wanted]


def _parser_of(info: FieldInfo, field: str, choices: Mapping[str, Any]) -> Callable[[str], Any]:
    """The argparse ``type`` of a field that takes a value (not a switch)."""
    if info.many:
        options = choices[info.choices]  # type: ignore[index]

        def names(text: str) -> tuple[str, ...]:
            parts = tuple(p.strip() for p in text.split(",") if p.strip())
            wrong = [p for p in parts if p not in options]
            if wrong or not parts:
                raise argparse.ArgumentTypeError(
                    "expected comma-separated names among "
                    + ", ".join(repr(o) for o in options)
                    + f"; got {text!r}"
                )
            return parts

        names.__name__ = field
        return names
    if info.range is None:
        return str
    number = ranged(info.range)
    if not info.words:
        return number

    def number_or_word(text: str) -> Any:
        if text in info.words:
            return text
        try:
            return number(text)
        except argparse.ArgumentTypeError as exc:
            words = " or ".join(repr(w) for w in info.words)
            raise argparse.ArgumentTypeError(f"{exc}, or {words}") from None

    number_or_word.__name__ = field
    number_or_word.range_name = info.range  # type: ignore[attr-defined] - read by the tests
    return number_or_word


def add_spec_arguments(
    parser: argparse.ArgumentParser,
    names: Iterable[str] | None = None,
    *,
    groups: Iterable[str] | None = None,
    defaults: Mapping[str, str] | None = None,
    group: argparse._ArgumentGroup | None = None,
    fields: Mapping[str, FieldInfo] | None = None,
) -> list[str]:
    """Add a flag for each field of the spec a command takes.

    Args:
        parser: the command's parser.
        names: the fields to offer; with ``groups``, the fields of those groups too
            (:data:`~dempref.learner_fields.GROUPS`); neither: every field.
        defaults: what an unset flag means, in words, where the command differs from the
            spec's default (``learn``: "the file's").
        group: the argument group to put every flag in (default: one group per part of
            the learner, :data:`~dempref.learner_fields.GROUPS`).
        fields: the table to read (default :data:`~dempref.learner_fields.FIELD_INFO`;
            the tests give a longer one).

    Returns:
        The fields offered. Each flag's value is the namespace's attribute of the field's
        name, ``None`` when the flag is not given.
    """
    table = FIELD_INFO if fields is None else fields
    offered = _names_of(names, groups, table)
    said = defaults or {}
    titled: dict[str, Any] = {g.title: g for g in parser._action_groups}
    for name in offered:
        info = table[name]
        title = GROUPS.get(info.group, info.group)
        place = group or titled.get(title)
        if place is None:
            place = titled[title] = parser.add_argument_group(title)
        text = f"{info.help} (default {said.get(name, info.default)})"
        flag = info.flag or "--" + name.replace("_", "-")
        if info.switch:
            action = place.add_argument(
                flag, dest=name, action=argparse.BooleanOptionalAction, default=None, help=text
            )
        else:
            action = place.add_argument(
                flag,
                dest=name,
                type=_parser_of(info, name, CHOICES),
                choices=None if info.choices is None or info.many else CHOICES[info.choices],
                default=None,
                metavar=info.metavar,
                help=text.replace("%", "%%"),
            )
        for alias in info.aliases:
            add_deprecated_alias(place, alias.flag, action, value=alias.value)
    known = tuple(parser.get_default(_FIELDS_KEY) or ())
    parser.set_defaults(**{_FIELDS_KEY: known + tuple(n for n in offered if n not in known)})
    return offered


class _Deprecated(argparse.Action):
    """A former flag: does what the new one does, and says so on stderr."""

    def __init__(
        self,
        option_strings: Sequence[str],
        dest: str,
        *,
        new: argparse.Action,
        value: str | None,
        **kwargs: Any,
    ) -> None:
        super().__init__(option_strings, dest, **kwargs)
        self.new = new
        self.value = value

    def __call__(
        self,
        parser: argparse.ArgumentParser,
        namespace: argparse.Namespace,
        values: Any,
        option_string: str | None = None,
    ) -> None:
        instead = self.new.option_strings[0] + ("" if self.value is None else f" {self.value}")
        print(
            f"{parser.prog}: warning: {option_string} is deprecated and will be removed in "
            f"the next release; use {instead}",
            file=sys.stderr,
        )
        if self.value is not None:
            values = self.new.type(self.value) if self.new.type else self.value
            before = getattr(namespace, self.dest, None)
            if isinstance(values, tuple) and isinstance(before, tuple):
                values = before + tuple(v for v in values if v not in before)
        setattr(namespace, self.dest, values)


def add_deprecated_alias(
    parser: argparse.ArgumentParser | argparse._ArgumentGroup,
    flag: str,
    new: argparse.Action,
    *,
    value: str | None = None,
) -> argparse.Action:
    """Accept the former ``flag`` for the flag of ``new`` (the action ``add_argument``
    returned), with a one-line deprecation warning; hidden from ``--help``.

    Args:
        value: for a former flag that took no value and stood for one: that value.
    """
    takes_value = value is None and new.nargs != 0
    return parser.add_argument(
        flag,
        dest=new.dest,
        action=_Deprecated,
        new=new,
        value=value,
        nargs=None if takes_value else 0,
        type=new.type if takes_value else None,
        choices=new.choices if takes_value else None,
        metavar=new.metavar,
        default=argparse.SUPPRESS,
        help=argparse.SUPPRESS,
    )


def spec_settings(args: argparse.Namespace) -> dict[str, Any]:
    """The spec's fields whose flags were given, by field name."""
    offered = getattr(args, _FIELDS_KEY, ())
    return {n: getattr(args, n) for n in offered if getattr(args, n, None) is not None}


def as_flags(message: str, names: Collection[str] | None = None) -> str:
    """The spec's message with its fields named as flags: ```n_samples``` becomes
    ``--samples``, ``reward='gp'`` becomes ``--reward gp``.

    Args:
        names: the fields to rename (default: every field of the spec).
    """
    for name in sorted(FIELD_INFO if names is None else names, key=len, reverse=True):
        flag = flag_of(name)
        message = message.replace(f"`{name}`", flag)
        message = re.sub(rf"\b{name}=(?:'([^']*)'|([\w.+-]+))", rf"{flag} \1\2", message)
    return message


def spec_from_args(args: argparse.Namespace, **fixed: Any) -> LearnerSpec:
    """The :class:`~dempref.learner_spec.LearnerSpec` of the flags given (and ``fixed``
    fields a command sets itself).

    Raises:
        InputError: the spec refuses the settings; the message names the flags.
    """
    from dempref.learner_spec import LearnerSpec

    try:
        return LearnerSpec(**{**spec_settings(args), **fixed})
    except InputError as exc:
        raise InputError(as_flags(str(exc))) from None
