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
