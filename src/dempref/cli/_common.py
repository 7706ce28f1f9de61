"""Helpers shared by the subcommands: terminal output and argument types."""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path
from typing import Any

from tqdm import tqdm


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
    tmp = out.with_name(out.name + ".tmp")
    tmp.write_text(json.dumps(payload, indent=2) + "\n")
    os.replace(tmp, out)
    return out
