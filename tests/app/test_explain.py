"""Explanations of a question: the events a person notices come first, features are named in
words, and nothing raw (a feature's short name, a number without a unit) reaches the text."""

import numpy as np

from dempref.app.explain import describe, events_text, explain
from dempref.domains.base import Notable

NAMES = ["lane", "speed", "heading", "collision"]
CRASH = Notable("crash", "crashes into the yellow car", 2.1)
OFF = Notable("off_road", "leaves the road", 3.0)


def test_an_event_of_one_option_comes_before_the_feature_differences():
    # A clearly keeps closer to the lane centre; collision, where B crashes, differs least.
    features = np.array([[6.0, 2.0, 16.0, 1.3], [3.0, 2.1, 15.9, 1.35]])
    explained = explain("driver", NAMES, features, np.ones(4), notable=[[], [CRASH]])
    assert explained["text"].startswith("B crashes into the yellow car; A keeps closer")
    assert explained["events"] == ["B crashes into the yellow car"]
    # The rest are similar, named in words, never by their short names.
    assert explained["text"].endswith(
        "They are similar in distance from the target speed, heading along the road and "
        "closeness to the other car."
    )


def test_events_of_both_options_in_time_order_then_the_shared_ones():
    text = events_text([[OFF, CRASH], [CRASH]])
    assert text == ["A leaves the road", "A crashes into the yellow car, and so does B"]
    text = events_text([[Notable("crash", "crashes", 2.0)], [Notable("off", "leaves", 1.0)]])
    assert text == ["B leaves", "A crashes"]  # the earlier first


def test_options_alike_but_for_an_event_say_so():
    features = np.array([[6.0, 2.0, 16.0, 1.3], [6.0, 2.0, 16.0, 1.3]])
    explained = explain("driver", NAMES, features, np.ones(4), notable=[[OFF], []])
    assert explained["text"].startswith("A leaves the road. Otherwise they are similar in")
    plain = explain("driver", NAMES, features, np.ones(4))
    assert plain["text"] == "A and B are very similar in every respect."


def test_a_trajectory_is_described_by_its_events_first():
    rng = np.random.default_rng(0)
    reference = rng.normal(size=(200, 4))
    text = describe("driver", NAMES, np.array([3.0, 0.0, 0.0, 0.0]), reference, notable=[CRASH])
    assert text.startswith("It crashes into the yellow car. Compared with the robot's random")


def test_an_uploaded_sets_features_keep_their_own_names():
    features = np.array([[1.0, 0.0], [0.0, 0.0]])
    text = explain("upload:abc", ["max_height", "width"], features, np.ones(2))["text"]
    assert text == "A scores higher on max height. They are similar in width."


def test_with_an_estimate_each_difference_is_told_of_the_option_it_favours():
    names = ["goal", "table", "obstacle"]
    # A is further from the goal (larger goal) and further from the box (larger obstacle).
    features = np.array([[1.0, 0.0, 1.0], [-1.0, 0.0, -1.0]])
    plain = explain("fetch", names, features, np.ones(3))["text"]
    assert plain.startswith("A stays further from the goal on average; A keeps further from")
    # The robot thinks closer to the goal and further from the box are better: a trade-off.
    told = explain("fetch", names, features, np.ones(3), weights=np.array([-0.8, 0.1, 0.6]))
    assert told["text"].startswith(
        "B stays closer to the goal on average; A keeps further from the box."
    )
    assert [item["option"] for item in told["items"][:2]] == ["B", "A"]


def test_a_difference_an_event_tells_is_not_told_again():
    names = ["range", "altitude", "flips", "basket"]
    flip = Notable("flip", "flips the capsule over", 1.0, "flips")
    features = np.array([[1.0, 0.0, 0.0, 0.0], [0.0, 0.0, 2.0, 0.0]])
    text = explain("tosser", names, features, np.ones(4), notable=[[], [flip]])["text"]
    assert text.startswith("B flips the capsule over; A throws the capsule further.")
    assert "often" not in text  # not "B flips the capsule more often" too
