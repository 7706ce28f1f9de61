"""What each domain says about its features in words: display names, readings in the domain's
units (checked on trajectories held at a known value), and the events a person notices."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from dempref.domains import domain_class
from dempref.domains.base import Domain, Trajectory

BUILT_IN = ("lds", "driver", "lunar_lander", "tosser", "fetch", "fetch_test")


@pytest.mark.parametrize("name", BUILT_IN)
def test_every_feature_has_words_and_a_monotone_reading(name):
    cls = domain_class(name)
    for feature in cls.feature_names:
        words = cls.feature_words(feature)
        assert feature in cls.display_names  # each built-in feature is named in words
        assert words.larger and words.smaller and words.larger != words.smaller
        assert "_" not in words.label  # never a raw name
        if words.reading is None:
            continue
        values = np.linspace(-3.0, 20.0, 400)
        quantity = np.asarray(words.reading.of(values))
        assert np.all(np.isfinite(quantity))
        steps = np.diff(quantity)
        assert np.all(steps >= -1e-9) or np.all(steps <= 1e-9), feature  # monotone


def test_a_domain_without_words_reads_generically():
    words = Domain.feature_words("max_height")
    assert (words.label, words.larger, words.smaller, words.reading) == (
        "max height",
        "scores higher on max height",
        "scores lower on max height",
        None,
    )


# ----- readings recover the value a trajectory held ---------------------------------------------
@settings(max_examples=30, deadline=None)
@given(
    off=st.floats(0.0, 0.5),
    tilt=st.floats(0.0, 1.4),
    v=st.floats(-0.5, 1.0),
    gap=st.floats(0.15, 1.0),
)
def test_driver_readings_recover_a_held_state(off, tilt, v, gap):
    from dempref.domains.driver import CAR_LENGTH, LANE_WIDTH, Driver

    driver = Driver()
    # Held at (x, θ, v) far behind the other car (whose closeness is then nil) ...
    held = np.tile([off * LANE_WIDTH, -1e3, np.pi / 2 - tilt, v], (51, 1))
    lane, speed, heading, _ = driver.trajectory_features(Trajectory(held, np.zeros((50, 2))))
    # ... or held `gap` road units straight behind the other car.
    behind = driver.other_states - [0.0, gap, 0.0, 0.0]
    collision = driver.trajectory_features(Trajectory(behind, np.zeros((50, 2))))[3]
    readings = Driver.readings
    assert readings["lane"].of(lane) == pytest.approx(off, abs=1e-6)
    assert readings["speed"].of(speed) == pytest.approx(100 * v, abs=1e-6)
    assert readings["heading"].of(heading) == pytest.approx(np.degrees(tilt), abs=1e-4)
    assert readings["collision"].of(collision) == pytest.approx(gap / CAR_LENGTH, rel=1e-6)


def test_fetch_readings_recover_a_held_gripper():
    pytest.importorskip("mujoco")
    from dempref.domains.fetch import (
        FEATURE_MEAN,
        FEATURE_STD,
        Fetch,
        FetchScene,
        fetch_raw_features,
    )

    scene = FetchScene()
    goal = np.asarray(scene.goal)
    top = scene.table_pos[2] + scene.table_half_size[2]
    grip = np.tile(goal + [0.0, 0.0, 0.2], (151, 1))  # 0.2 m above the goal
    standardized = (fetch_raw_features(grip, scene) - FEATURE_MEAN) / FEATURE_STD
    readings = Fetch.readings
    assert readings["goal"].of(standardized[0]) == pytest.approx(0.2, abs=1e-9)
    assert readings["table"].of(standardized[1]) == pytest.approx(goal[2] + 0.2 - top, abs=1e-9)
    box = np.linalg.norm(grip[0] - np.asarray(scene.obstacle_pos))
    assert readings["obstacle"].of(standardized[2]) == pytest.approx(box, abs=1e-9)


def test_lander_readings_recover_a_held_pose():
    pytest.importorskip("gymnasium")
    from dempref.domains.lunar_lander import FEATURE_MEAN, FEATURE_STD, LunarLander, raw_features

    observations = np.zeros((100, 8))
    observations[:, 0], observations[:, 1] = 0.3, 0.4  # 0.5 half-screens from the pad
    observations[:, 4] = np.radians(10.0)
    features = (raw_features(observations) - FEATURE_MEAN) / FEATURE_STD
    readings = LunarLander.readings
    assert readings["pad_distance"].of(features[0]) == pytest.approx(0.5, abs=1e-9)
    assert readings["angle"].of(features[1]) == pytest.approx(10.0, abs=1e-9)
    assert readings["final_distance"].of(features[3]) == pytest.approx(0.5, abs=1e-9)
    assert "velocity" not in readings  # read by its rank instead


def test_tosser_readings_recover_a_toss():
    pytest.importorskip("mujoco")
    from dempref.domains.tosser import (
        CAPSULE_ROLL,
        CAPSULE_Y,
        CAPSULE_Z,
        Tosser,
        tosser_features,
    )

    qpos = np.zeros((800, 5))
    qpos[:, CAPSULE_Y] = np.linspace(0.0, -0.95, 800)  # ends 0.05 m beyond the near basket
    qpos[:, CAPSULE_Z] = -0.85  # lying at a basket's height
    qpos[:400, CAPSULE_Z] = -0.6  # 0.4 m above the floor before that
    qpos[:, CAPSULE_ROLL] = np.linspace(0.0, 3 * np.pi, 800)  # one and a half turns
    features = tosser_features(qpos)
    readings = Tosser.readings
    assert readings["range"].of(features[0]) == pytest.approx(0.95)
    assert readings["altitude"].of(features[1]) == pytest.approx(0.4)
    assert readings["flips"].of(features[2]) == pytest.approx(1.5)
    assert readings["basket"].of(features[3]) == pytest.approx(0.05)


def test_lds_readings_are_the_mean_speed_and_distance():
    from dempref.domains.lds import LDS

    lds = LDS()
    trajectory = lds.rollout(lds.sample_params(1, rng=4)[0])
    features = lds.trajectory_features(trajectory)
    positions, velocities = trajectory.states[1:, 0::2], trajectory.states[1:, 1::2]
    for k in range(3):
        speed = LDS.readings[f"speed{k + 1}"].of(features[2 * k])
        distance = LDS.readings[f"dist{k + 1}"].of(features[2 * k + 1])
        assert speed == pytest.approx(np.abs(velocities[:, k]).mean())
        assert distance == pytest.approx(np.abs(positions[:, k] - 1.0).mean())


def test_a_reading_formats_its_unit():
    from dempref.domains.driver import Driver

    assert Driver.readings["heading"].format(16.0) == "12°"
    assert Driver.readings["lane"].format(6.0) == "0.31 lane widths"


# ----- what a person notices --------------------------------------------------------------------
def test_driver_notices_a_crash_leaving_the_road_and_turning_round():
    from dempref.domains.driver import Driver

    driver = Driver()
    states = np.tile([0.0, -1.0, np.pi / 2, 0.5], (51, 1))
    other = driver.other_states.copy()
    states[20:, :2] = other[20:, :2] + [0.02, 0.05]  # on the other car from step 20
    states[35:, 0] = 0.4  # then beyond the road's edge (0.255) ...
    states[45:, 2] = -np.pi / 2  # ... and facing backwards
    trajectory = Trajectory(states, np.zeros((50, 2)), {"other_states": other})
    found = [(e.kind, round(e.time, 6)) for e in driver.notable(trajectory)]
    assert found == [("crash", 2.0), ("off_road", 3.5), ("turns_round", 4.5)]
    calm = Trajectory(np.tile([0.0, -1.0, np.pi / 2, 0.5], (51, 1)), np.zeros((50, 2)))
    assert driver.notable(calm) == []


def test_lander_notices_how_the_flight_ends():
    pytest.importorskip("gymnasium")
    from dempref.domains.lunar_lander import LunarLander

    cls = LunarLander

    def ending(x, reward, terminated=True):
        states = np.zeros((11, 8))
        states[-1, 0] = x
        extra = {"rewards": np.r_[np.zeros(9), reward], "terminated": terminated}
        return [e.kind for e in cls.notable(cls, Trajectory(states, np.zeros((10, 2)), extra))]

    assert ending(1.1, -100.0) == ["off_screen"]
    assert ending(0.5, -100.0) == ["crash"]
    assert ending(0.05, 100.0) == ["landed"]
    assert ending(0.6, 100.0) == ["landed_off"]
    assert ending(0.0, 0.3, terminated=False) == []


def test_tosser_notices_a_flip_and_a_landing_in_a_basket():
    pytest.importorskip("mujoco")
    from dempref.domains.tosser import CAPSULE_ROLL, CAPSULE_Y, Tosser

    states = np.zeros((1001, 10))
    states[201:, CAPSULE_ROLL] = np.linspace(0.0, 2 * np.pi, 800)  # a full turn
    states[-1, CAPSULE_Y] = -1.42  # in the far basket
    found = Tosser.notable(Tosser, Trajectory(states, np.zeros((1000, 2))))
    assert [e.kind for e in found] == ["flip", "basket"]
    assert found[0].time == pytest.approx((201 + 400) * 0.002, abs=0.004)  # half a turn in
    assert "far basket" in found[1].phrase


def test_fetch_notices_the_box_the_goal_and_the_table():
    pytest.importorskip("mujoco")
    from dempref.domains.fetch import Fetch, FetchScene

    scene = FetchScene()
    grip = np.tile([1.0, 0.2, 0.8], (151, 1))  # away from everything
    grip[30:40] = scene.obstacle_pos
    grip[60:70] = scene.goal
    fake = type("F", (), {"scene": scene, "dt": Fetch.dt})()
    found = Fetch.notable(fake, Trajectory(np.hstack([grip, np.zeros((151, 30))]), np.zeros(0)))
    # The goal lies on the table top (z = 0.4): reaching it touches the table too.
    assert [(e.kind, round(e.time, 6)) for e in found] == [
        ("box", 0.3),
        ("goal", 0.6),
        ("table", 0.6),
    ]
