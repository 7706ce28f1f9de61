"""The app reads what a domain declares about itself, with the base class's defaults when it
cannot (an uploaded set, a missing optional dependency)."""

from dempref.app import facts
from dempref.app.explain import feature_phrase, lower_phrase
from dempref.domains import Domain
from dempref.domains.driver import Driver
from dempref.errors import DependencyNotInstalled


def test_a_registered_domain_answers_with_its_class():
    assert facts.domain_facts("driver") is Driver
    assert feature_phrase("driver", "lane") == Driver.phrases["lane"][0]
    assert lower_phrase("driver", "lane") == Driver.phrases["lane"][1]


def test_uploads_unknown_names_and_missing_dependencies_take_the_defaults(monkeypatch):
    assert facts.domain_facts("upload:0123") is Domain
    assert facts.domain_facts("nowhere") is Domain
    assert feature_phrase("upload:0123", "max_height") == "scores higher on max height"

    def missing(name):
        raise DependencyNotInstalled("gymnasium", "domains")

    monkeypatch.setattr(facts, "domain_class", missing)
    assert facts.domain_facts("lunar_lander") is Domain


def test_the_page_has_every_drawing_and_live_teleoperation_a_domain_may_declare():
    """``Presentation`` names the page's drawers and live controls; static/app.js and
    static/teleop.js define exactly those, and every built-in domain declares one of them
    (or none) and its teleoperation agrees."""
    import re
    from pathlib import Path

    import pytest

    from dempref.domains import domain_class, names
    from dempref.domains.base import DRAWERS, LIVE_SIMULATORS, Presentation
    from dempref.errors import InputError

    static = Path(facts.__file__).with_name("static")
    script = (static / "app.js").read_text()
    block = script[
        script.index("const DRAWERS = {") : script.index("};", script.index("const DRAWERS"))
    ]
    assert set(re.findall(r'^  "?([\w-]+)"?: \{', block, re.M)) == set(DRAWERS)
    live = (static / "teleop.js").read_text()
    assert "return { lander, arm: fetchArm };" in live and set(LIVE_SIMULATORS) == {"lander", "arm"}
    for name in names():
        presentation = domain_class(name).presentation
        assert presentation.drawer in (*DRAWERS, None)
        assert (presentation.live is not None) == (domain_class(name).teleoperation == "server")
    with pytest.raises(InputError, match="`drawer` must be one of"):
        Presentation(drawer="driver", drawn_size=(1, 1))
    with pytest.raises(InputError, match="needs `drawn_size`"):
        Presentation(drawer="road")
