"""What each domain declares about itself: teleoperation, speed, phrases, reference weights."""

import pytest

from dempref.domains import Domain, domain_class, names, register
from dempref.domains import base as registry
from dempref.errors import InputError

BUILT_IN = ("lds", "driver", "lunar_lander", "tosser", "fetch", "fetch_test")


@pytest.mark.parametrize("name", BUILT_IN)
def test_every_fact_is_declared_on_the_class_and_well_formed(name):
    cls = domain_class(name)
    assert cls.name == name
    assert cls.teleoperation in ("browser", "server", None)
    assert cls.speed in ("fast", "slow")
    assert set(cls.phrases) == set(cls.feature_names)  # one pair of phrases per feature
    for larger, smaller in cls.phrases.values():
        assert larger and smaller and larger != smaller
    if cls.reference_weights is not None:
        assert len(cls.reference_weights) == len(cls.feature_names)
    # Only a slow simulator declares a rollout time (the app sizes its first stage by it).
    assert cls.rollout_seconds is None or (cls.speed == "slow" and cls.rollout_seconds > 0)


def test_the_facts_of_the_built_in_domains():
    facts = {
        name: (domain_class(name).teleoperation, domain_class(name).speed) for name in BUILT_IN
    }
    assert facts == {
        "lds": (None, "fast"),
        "driver": ("browser", "fast"),
        "lunar_lander": ("server", "slow"),
        "tosser": (None, "slow"),
        "fetch": ("server", "slow"),
        "fetch_test": ("server", "slow"),  # Fetch in another scene
    }


HAND_TUNED = {
    "driver": (0.5, -0.2, 0.2, -0.7),
    "lunar_lander": (-0.4, 0.4, -0.2, -0.7),
    "fetch": (-0.9, -0.3, 0.6),
}
"""The true weights of the paper's demonstration runs (the authors' code)."""


def test_the_reference_weights_are_the_papers_hand_tuned_weights():
    for name in BUILT_IN:
        expected = HAND_TUNED.get(name.removesuffix("_test"))
        assert domain_class(name).reference_weights == expected, name


def test_the_class_is_found_without_making_a_domain(monkeypatch):
    from dempref.domains.driver import Driver

    def refuse(self):
        raise AssertionError("domain_class made a domain")

    monkeypatch.setattr(Driver, "__init__", refuse)
    assert domain_class("driver") is Driver


def test_domain_class_of_registered_classes_and_plain_factories(monkeypatch):
    from dempref.domains.lds import LDS

    monkeypatch.setattr(registry.DOMAINS, "_entries", dict(registry.DOMAINS._entries))
    register("lds_class", LDS)
    register("lds_factory", lambda: LDS())
    assert domain_class("lds_class") is LDS and domain_class("lds_factory") is LDS
    assert names(registration_order=True)[-2:] == ["lds_class", "lds_factory"]
    assert names() == sorted(names())
    with pytest.raises(InputError, match="unknown domain 'nowhere'"):
        domain_class("nowhere")


def test_a_domain_without_facts_takes_the_defaults():
    assert (Domain.teleoperation, Domain.speed, dict(Domain.phrases)) == (None, "slow", {})
    assert Domain.reference_weights is None


def test_the_registry_refuses_unknown_names_and_arguments():
    from dempref.domains import make
    from dempref.errors import InputError

    with pytest.raises(InputError, match="unknown domain 'lsd'"):
        make("lsd")
    with pytest.raises(InputError, match="takes no argument 'bogus'; it takes none"):
        make("lds", bogus=1)
    with pytest.raises(InputError, match="takes no argument 'bogus'; it takes n_threads"):
        make("fetch", bogus=1, n_threads=1)
