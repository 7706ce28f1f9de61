"""Helpers shared by the subcommands: terminal output, argument types, output checks."""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path
from typing import TYPE_CHECKING, Any

from dempref.cli import _names
from dempref.errors import InputError
from dempref.files import atomic_write_text

if TYPE_CHECKING:
    from tqdm import tqdm


class OneLineParser(argparse.ArgumentParser):
    """An argument parser whose errors are one line on stderr (exit code 2), like the
    errors of the commands themselves."""

    def error(self, message: str) -> None:  # type: ignore[override]
        self.exit(2, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


def _integer(text: str, minimum: int) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected an integer; got {text!r}") from None
    if value < minimum:
        raise argparse.ArgumentTypeError(f"must be an integer >= {minimum}; got {value}")
    return value


def nonnegative_int(text: str) -> int:
    """An integer >= 0, e.g. a seed (an argparse type)."""
    return _integer(text, 0)


def positive_int(text: str) -> int:
    """An integer >= 1 (an argparse type)."""
    return _integer(text, 1)


def check_output_file(option: str, path: str | os.PathLike | None) -> None:
    """Make sure ``path`` can be written, before a long run whose result would be lost.

    Raises:
        InputError: ``path`` is a directory, lies under a file, or cannot be created.
    """
    if path is None:
        return
    out = Path(path)
    if out.is_dir():
        raise InputError(f"{option} {str(out)!r} is a directory; give a file name.")
    _check_writable_dir(option, out.parent, str(out))


def check_output_dir(option: str, path: str | os.PathLike) -> None:
    """Make sure files can be written in the folder ``path`` (created if missing)."""
    out = Path(path)
    if out.exists() and not out.is_dir():
        raise InputError(f"{option} {str(out)!r} is a file; give a folder.")
    _check_writable_dir(option, out, str(out))


def _check_writable_dir(option: str, folder: Path, shown: str) -> None:
    try:
        folder.mkdir(parents=True, exist_ok=True)
        probe = folder / f".dempref-write-check-{os.getpid()}"
        probe.write_bytes(b"")
        probe.unlink()
    except OSError as exc:
        reason = exc.strerror or type(exc).__name__
        raise InputError(f"{option} {shown!r} cannot be written ({reason}).") from None


def float_list(text: str) -> tuple[float, ...]:
    """Parse ``"0.5,-0.2,0.1"`` into floats (an argparse type)."""
    try:
        return tuple(float(part) for part in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"expected comma-separated numbers such as 0.5,-0.2,0.1; got {text!r}"
        ) from None


def progress(total: int, description: str, *, disable: bool = False, unit: str = "query") -> tqdm:
    """A progress bar on stderr (hidden when stderr is not a terminal and CI is set)."""
    from tqdm import tqdm  # here: the parsers (and --help) do without it

    quiet = disable or (os.environ.get("CI") and not sys.stderr.isatty())
    return tqdm(
        total=total,
        desc=description,
        unit=unit,
        leave=False,
        disable=bool(quiet),
        file=sys.stderr,
    )


def write_json(path: str | os.PathLike, payload: Any) -> Path:
    """Write ``payload`` as indented JSON atomically and return the path."""
    out = Path(path)
    out.parent.mkdir(parents=True, exist_ok=True)
    return atomic_write_text(out, json.dumps(payload, indent=2) + "\n")


def _lengthscale(text: str) -> float | str:
    """A GP lengthscale: a number, or ``median`` (an argparse type)."""
    if text == "median":
        return text
    try:
        return float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number or 'median'; got {text!r}") from None


def add_reward_arguments(parser: argparse.ArgumentParser) -> None:
    """``--reward linear|gp`` and the GP's settings; unset options keep the
    :class:`~dempref.learner_spec.LearnerSpec` defaults."""
    defaults = _names.GP_DEFAULTS
    group = parser.add_argument_group("reward model")
    group.add_argument(
        "--reward",
        choices=_names.REWARDS,
        default="linear",
        help="linear (default): w . Phi on the unit ball; gp: a Gaussian-process reward "
        "over standardized features (random Fourier features)",
    )
    group.add_argument(
        "--gp-kernel", choices=_names.KERNELS, default=None, help=f"default {defaults['gp_kernel']}"
    )
    group.add_argument(
        "--gp-features",
        type=positive_int,
        default=None,
        metavar="D",
        help=f"random Fourier features, even (default {defaults['gp_features']})",
    )
    group.add_argument(
        "--gp-lengthscale",
        type=_lengthscale,
        default=None,
        metavar="L",
        help="in standardized feature units, or 'median' (default: the median distance "
        "between standardized trajectories)",
    )
    group.add_argument(
        "--gp-signal",
        type=float,
        default=None,
        metavar="S",
        help="prior standard deviation of a trajectory's reward "
        f"(default {defaults['gp_signal']:g})",
    )
    group.add_argument(
        "--gp-seed",
        type=nonnegative_int,
        default=None,
        metavar="S",
        help=f"seed of the random frequencies (default {defaults['gp_seed']})",
    )
    group.add_argument(
        "--gp-linear",
        type=float,
        default=None,
        metavar="S",
        help="prior scale of a linear part added to the GP "
        f"(default {defaults['gp_linear']:g}: none)",
    )


def reward_settings(args: argparse.Namespace) -> dict[str, Any]:
    """The :class:`~dempref.learner_spec.LearnerSpec` fields of the reward options given
    (``--gp-features`` sets ``gp_features``, and so on)."""
    from dempref.learner_spec import GP_FIELDS

    given = {name: getattr(args, name) for name in GP_FIELDS}
    return {"reward": args.reward, **{k: v for k, v in given.items() if v is not None}}
