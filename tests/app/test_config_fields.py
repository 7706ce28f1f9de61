"""The learner settings of a session request are made from the spec's metadata: the schema
lists each with its description and range, the former name still works, and a bad value
gets the spec's message."""

import pytest

from dempref.app import config
from dempref.learner_spec import FIELD_INFO, LearnerSpec
from dempref.ranges import RANGES


@pytest.fixture
def schema(client):
    body = client.get("/openapi.json").json()["components"]["schemas"]["SessionRequest"]
    return body["properties"]


def test_openapi_lists_every_exposed_spec_field_with_its_description(schema):
    for name in config.APP_FIELDS:
        assert name in schema, name
        assert schema[name]["description"].startswith(FIELD_INFO[name].help), name


def test_the_schema_takes_its_bounds_and_names_from_the_spec(schema):
    cost = next(s for s in schema["cost"]["anyOf"] if s.get("type") == "number")
    assert (cost["minimum"], cost["maximum"]) == (RANGES["cost"].low, RANGES["cost"].high)
    assert schema["cost_kind"]["enum"] == ["constant", "interpretability"]
    assert schema["choice"]["enum"] == ["strict", "weak"]  # the choices a button answers
    assert schema["reward"]["default"] == LearnerSpec().reward


def test_a_field_added_to_the_exposed_ones_is_in_the_request(monkeypatch):
    annotation, field = config.request_field("n_samples")
    assert field.default == 100 and field.description.startswith("belief samples kept")
    assert any(getattr(m, "ge", None) == 1 for m in field.metadata)


def test_the_former_name_query_type_still_chooses_the_model(client, start_session):
    sid, headers = start_session(client, query_type="strict")
    assert client.get(f"/api/sessions/{sid}", headers=headers).json()["config"]["choice"] == (
        "strict"
    )
    sid, headers = start_session(client, choice="strict")
    assert client.get(f"/api/sessions/{sid}", headers=headers).json()["config"]["choice"] == (
        "strict"
    )


@pytest.mark.parametrize(
    "body, message",
    [
        ({"choice": "ranking"}, "`choice` must be one of 'strict', 'weak'; got 'ranking'"),
        ({"query_type": "ranking"}, "`choice` must be one of 'strict', 'weak'"),
        ({"cost_kind": "other"}, "`cost_kind` must be one of 'constant', 'interpretability'"),
        ({"reward": "gp", "demo_likelihood": "paper"}, "use demo_likelihood='inclusive'"),
    ],
)
def test_a_bad_setting_gets_the_specs_message(client, body, message):
    response = client.post("/api/sessions", json=body)
    assert response.status_code in (400, 422) and message in response.json()["detail"]


def test_a_stored_session_in_the_former_names_still_has_its_learner():
    stored = {"query_type": "strict", "acquisition": "information", "cost": 0.0,
              "cost_kind": "constant", "beta_demo": None, "n_samples": 50}  # fmt: skip
    assert config.learner_spec(stored).choice == "strict"
