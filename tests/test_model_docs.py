"""docs/model.md and docs/domains.md state the numbers the code uses.

A default or a constant changed in the code without its page fails here; the check
reads each number from the code and looks for it, written as the page writes it.
"""

import dataclasses
import re
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]


def page(name: str) -> str:
    """The page's text with runs of white space made one space and Unicode minus signs ASCII."""
    text = (ROOT / "docs" / name).read_text()
    return re.sub(r"\s+", " ", text.replace("−", "-"))


def test_the_model_page_states_the_defaults():
    from dempref.core.belief import (
        BETA_DEMO_MAX,
        BETA_MAX,
        DEFAULT_BETA_DEMO,
        DELTA_MAX,
        SamplerSettings,
    )
    from dempref.core.choice import MAX_RANKED_OPTIONS
    from dempref.learner import DEFAULT_NORMALIZER_SIZE, NORMALIZER_SEED
    from dempref.queries.batch import DEFAULT_REDUCED_SIZE
    from dempref.queries.continuous import DEFAULT_QUERY_EVALUATIONS
    from dempref.queries.sets import DEFAULT_MAX_PAIRS
    from dempref.queries.tuples import DEFAULT_MAX_TUPLES
    from dempref.users import DEFAULT_BETA

    text = page("model.md")
    beta_demo = ", ".join(f'"{k}": {v!r}' for k, v in DEFAULT_BETA_DEMO.items())
    expected = [
        f"`DEFAULT_BETA_DEMO = {{{beta_demo}}}`",
        f"`DELTA_MAX = {DELTA_MAX:g}`",
        f"`BETA_MAX = {BETA_MAX:g}`",
        f"`BETA_DEMO_MAX = {BETA_DEMO_MAX:g}`",
        f"(default {DEFAULT_NORMALIZER_SIZE:,}) trajectories",
        f"a fixed draw with seed {NORMALIZER_SEED}",
        f"(`reduced_size`, default {DEFAULT_REDUCED_SIZE})",
        f"A budget of {DEFAULT_QUERY_EVALUATIONS:,} rolled-out trajectories",
        f"or {DEFAULT_MAX_PAIRS:,} distinct pairs",
        f"or {DEFAULT_MAX_TUPLES:,} drawn",
        f"$2 \\le K \\le {MAX_RANKED_OPTIONS}$",
        f"$\\beta = {DEFAULT_BETA:g}$ (`DEFAULT_BETA`",
    ]
    for field in dataclasses.fields(SamplerSettings):
        value = field.default
        shown = str(value).lower() if isinstance(value, bool) else f"{value:g}"
        expected.append(re.compile(rf"\| `{field.name}`[^|]*\| {re.escape(shown)} \|"))
    missing = [
        e.pattern if isinstance(e, re.Pattern) else e
        for e in expected
        if not (e.search(text) if isinstance(e, re.Pattern) else e in text)
    ]
    assert not missing, f"docs/model.md does not state: {missing}"


def _numbers(*values: object) -> list[str]:
    """Every value written with all its digits, as the pages write it (``1``, not ``1.0``)."""
    flat = np.concatenate([np.atleast_1d(np.asarray(v, dtype=float)) for v in values])
    return [repr(float(v)).removesuffix(".0") for v in flat]


def _missing_numbers(text: str, numbers: list[str]) -> list[str]:
    """The numbers that ``text`` does not hold as whole numbers (sign included)."""
    return [n for n in numbers if not re.search(rf"(?<![\d.-]){re.escape(n)}(?!\.?\d)", text)]


def test_the_domains_page_states_lds_and_driver_constants():
    from dempref.domains import driver, lds

    numbers = _numbers(
        lds.POSITION_GAIN,
        lds.INPUT_GAIN,
        lds.SPEED_SCALE,
        lds.DIST_SCALE,
        lds.LDS.control_high,
        driver.FEATURE_SCALE,
        driver.LANE_SHARPNESS,
        driver.COLLISION_WEIGHTS,
        driver.LANE_CENTERS,
        driver.FENCE_X,
        driver.ROBOT_START[[0, 1, 3]],
        driver.OTHER_START[[0, 1, 3]],
        driver.DT,
    )
    missing = _missing_numbers(page("domains.md"), numbers)
    assert not missing, f"docs/domains.md does not state the code's {missing}"


def test_the_domains_page_states_the_simulators_constants():
    pytest.importorskip("mujoco")
    pytest.importorskip("gymnasium")
    from dempref.domains import fetch, lunar_lander, tosser

    numbers = _numbers(
        lunar_lander.FEATURE_MEAN,
        lunar_lander.FEATURE_STD,
        tosser.RANGE_SCALE,
        tosser.ALTITUDE_SCALE,
        tosser.FLIPS_SCALE,
        tosser.BASKET_SCALE,
        -np.asarray(tosser.BASKET_Y),  # written y_T + 0.9
        -tosser.BASKET_Z,
        tosser.Tosser.initial_low,
        tosser.Tosser.initial_high,
        fetch.FEATURE_MEAN,
        fetch.FEATURE_STD,
        fetch.ACTION_SCALE,
        fetch.TRAIN_SCENE.table_pos,
        fetch.TRAIN_SCENE.table_half_size,
        fetch.TRAIN_SCENE.obstacle_pos,
        fetch.TRAIN_SCENE.obstacle_half_size,
        fetch.TRAIN_SCENE.goal,
        fetch.TEST_SCENE.obstacle_pos,
        fetch.TEST_SCENE.obstacle_half_size,
        fetch.TEST_SCENE.goal,
    )
    missing = _missing_numbers(page("domains.md"), numbers)
    assert not missing, f"docs/domains.md does not state the code's {missing}"


def test_a_changed_constant_is_missed():
    text = "c = (0.3805254, 0.11415762), scale 0.25019166, mean -6.34069194"
    assert _missing_numbers(text, ["0.3805254", "0.11415762", "0.25019166", "-6.34069194"]) == []
    changed = ["0.380525", "0.1141576", "6.34069194", "0.2501917", "0.250191"]
    assert _missing_numbers(text, changed) == changed
    assert _numbers([1.0, -0.5], 30.0) == ["1", "-0.5", "30"]
