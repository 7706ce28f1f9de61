"""The export of a session: everything it holds, as the download and the API give it."""

from __future__ import annotations

from typing import Any

from dempref.app.replay import SessionLog
from dempref.app.resources import Resources
from dempref.app.store import Store
from dempref.core.choice import ABOUT_EQUAL


def export_session(
    session_id: str, store: Store, resources: Resources, log: SessionLog
) -> dict[str, Any]:
    """Configuration, demonstrations, queries with answers and timings, the requests for
    more questions, and the belief samples of session ``session_id``."""
    live = log.live(session_id)
    row = store.session(session_id)
    names = resources.feature_names(live.config)
    query_set = live.learner.query_set
    demonstrations, queries, more = [], [], []
    for event in store.events(session_id):
        if event.kind == "demonstration":
            demonstrations.append({"seq": event.seq, "created": event.created, **event.payload})
        elif event.kind == "more":
            more.append({"seq": event.seq, "created": event.created, **event.payload})
        else:
            payload = dict(event.payload)
            code = payload["answer"]
            payload["answer_label"] = "about_equal" if code == ABOUT_EQUAL else "AB"[code]
            payload["features"] = query_set.query(payload["index"]).tolist()
            queries.append({"seq": event.seq, "query_id": event.query_id, **payload})
    return {
        "session": {
            "id": session_id,
            "created": row.created,
            "config": live.config,
            "done": live.done_reason is not None,
            "reason": live.done_reason,
        },
        "feature_names": names,
        "demonstrations": demonstrations,
        "queries": queries,
        "asked_more": more,
        "estimate": live.learner.estimate().tolist(),
        "belief_samples": live.learner.samples.weights.tolist(),
        "belief_names": names
        if live.learner.reward.spec.linear_in_features
        else [f"v{i}" for i in range(live.learner.samples.weights.shape[1])],
    }
