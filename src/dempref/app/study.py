"""User-study mode: the paper's protocol for comparing algorithms with real people.

An experimenter defines a study (domain, the algorithms to compare, questions
per algorithm) protected by a password. Each participant who joins gets one
hidden session per algorithm; their questions are interleaved in a random
order the participant does not see. After every answer the participant rates
"It was easy to choose between the trajectories" (7-point Likert) and "Can you
tell the difference between the options?" (yes/no), stored in the same
transaction as the answer. At the end, for every pair of algorithms, the
trajectories optimized under each one's learned weights are shown for a final
7-point comparison. The dashboard lists participants and exports everything.

Nothing a participant receives names a hidden session: a question's number is
the participant's own count, its id and every media URL are opaque per
participant (:func:`~dempref.app.security.opaque_id`, an HMAC under a key kept with
the participant),
and the media routes resolve those ids through the store.
"""

import hashlib
import hmac
import itertools
import secrets
import sqlite3
from typing import Annotated, Any, Literal

import numpy as np
from pydantic import BeforeValidator, Field, StrictBool

from dempref.app.config import (
    Acquisition,
    DemoLikelihood,
    DomainName,
    Integer,
    QueryType,
    Strict,
    integral,
)
from dempref.app.errors import Conflict, Forbidden, NotFound
from dempref.app.security import (
    JOIN_LIMIT,
    PASSWORD_LIMIT,
    STUDY_LIMIT,
    RateLimits,
    check_token,
    new_token,
    opaque_id,
    participant_key,
    token_hash,
)
from dempref.app.sessions import SessionManager
from dempref.core.belief import DEMO_LIKELIHOODS

ITEM_EASY = "It was easy to choose between the trajectories"
ITEM_DIFFERENCE = "Can you tell the difference between the options?"
ITEM_FINAL = (
    "Which robot learned better what you want? (1: left much better ... 7: right much better)"
)


class Algorithm(Strict):
    """One algorithm of a study."""

    acquisition: Acquisition = "information"
    query_type: QueryType = "weak"
    name: str | None = Field(None, max_length=60)


class StudyRequest(Strict):
    """A new study."""

    domain: DomainName = "driver"
    algorithms: list[Algorithm] = Field(min_length=1, max_length=6)
    questions_per_algorithm: Integer = Field(10, ge=1, le=100)
    password: str = Field(min_length=4, max_length=200)
    cost: float = Field(0.0, ge=0.0, le=100.0)
    demo_likelihood: DemoLikelihood = DEMO_LIKELIHOODS[0]
    beta_demo: float | None = Field(None, ge=0.0, le=1000.0)


class StudyAnswer(Strict):
    """An answer to the participant's open question, with the two survey items."""

    query_id: str = Field(max_length=100)
    answer: Annotated[Literal[0, 1, "about_equal"], BeforeValidator(integral)] = Field(
        description='0 (A), 1 (B) or "about_equal"'
    )
    easy: Integer = Field(ge=1, le=7, description=ITEM_EASY + " (1-7)")
    distinguishable: StrictBool = Field(description=ITEM_DIFFERENCE)


class FinalRating(Strict):
    """The final 7-point comparison of the current pair of algorithms."""

    rating: Integer = Field(ge=1, le=7)


def _password_hash(password: str, salt: bytes | None = None) -> str:
    salt = salt or secrets.token_bytes(16)
    digest = hashlib.pbkdf2_hmac("sha256", password.encode(), salt, 100_000)
    return salt.hex() + ":" + digest.hex()


def _check_password(password: str | None, stored: str) -> None:
    salt, _ = stored.split(":")
    if not password or not hmac.compare_digest(
        _password_hash(password, bytes.fromhex(salt)), stored
    ):
        raise Forbidden(
            "that is not the experimenter password of this study; check it and try again."
        )


class Studies:
    """Study logic over the session manager."""

    def __init__(self, manager: SessionManager, limits: RateLimits | None = None) -> None:
        self.manager = manager
        self.store = manager.store
        self.limits = limits if limits is not None else RateLimits(manager.store)

    def create(self, body: StudyRequest, client: str = "") -> str:
        """Store a study; returns its id (at most :data:`STUDY_LIMIT` per client)."""
        self.limits.check(STUDY_LIMIT, client)
        algorithms = []
        for i, a in enumerate(body.algorithms):
            name = a.name or f"{a.acquisition}/{a.query_type}"
            if any(x["name"] == name for x in algorithms):
                name = f"{name} #{i + 1}"
            algorithms.append(
                {"name": name, "acquisition": a.acquisition, "query_type": a.query_type}
            )
        config = {
            "domain": body.domain,
            "algorithms": algorithms,
            "questions_per_algorithm": body.questions_per_algorithm,
            "cost": body.cost,
            "demo_likelihood": body.demo_likelihood,
            "beta_demo": body.beta_demo,
        }
        self.manager.check_config({"domain": body.domain})
        study_id = secrets.token_hex(8)
        self.store.create_study(study_id, _password_hash(body.password), config)
        self.limits.count(STUDY_LIMIT, client)
        return study_id

    def config(self, study_id: str) -> dict:
        """The study's configuration."""
        stored = self.store.study(study_id)
        if stored is None:
            raise NotFound(f"study {study_id!r} does not exist.")
        return stored[1]

    def authorized_config(self, study_id: str, password: str | None, client: str) -> dict:
        """The configuration, for the experimenter: the password is checked, and a client
        with too many wrong ones (:data:`PASSWORD_LIMIT`) waits, right or wrong."""
        stored = self.store.study(study_id)
        if stored is None:
            raise NotFound(f"study {study_id!r} does not exist.")
        self.limits.check(PASSWORD_LIMIT, client)
        try:
            _check_password(password, stored[0])
        except Forbidden:
            self.limits.count(PASSWORD_LIMIT, client)
            raise
        return stored[1]

    def join(self, study_id: str, client: str = "") -> tuple[str, str, list[str]]:
        """A new participant: one session per algorithm, a random interleaving (at most
        :data:`~dempref.app.security.JOIN_LIMIT` joins per client)."""
        config = self.config(study_id)
        self.limits.check(JOIN_LIMIT, client)
        participant_id = secrets.token_hex(8)
        token = new_token()
        seed = secrets.randbelow(2**31)
        sessions = []
        for algorithm in config["algorithms"]:
            session_id, _ = self.manager.create(
                {
                    "domain": config["domain"],
                    "acquisition": algorithm["acquisition"],
                    "query_type": algorithm["query_type"],
                    "max_queries": config["questions_per_algorithm"],
                    "cost": config["cost"],
                    "demo_likelihood": config.get("demo_likelihood", "paper"),
                    "beta_demo": config["beta_demo"],
                },
                study_id=study_id,
                participant_id=participant_id,
                token=token,
            )
            sessions.append(session_id)
        rng = np.random.default_rng(seed)
        n = len(sessions)
        media_key = secrets.token_hex(16)
        order = rng.permutation(np.repeat(np.arange(n), config["questions_per_algorithm"]))
        pairs = [list(p) for p in itertools.combinations(range(n), 2)]
        pairs = [pairs[i] for i in rng.permutation(len(pairs))]
        pairs = [p if rng.random() < 0.5 else p[::-1] for p in pairs]  # which side is left
        self.store.create_participant(
            participant_id,
            study_id,
            token_hash(token),
            {
                "sessions": sessions,
                "order": order.tolist(),
                "final_pairs": pairs,
                "seed": seed,
                "media_key": media_key,
            },
        )
        self.limits.count(JOIN_LIMIT, client)
        return participant_id, token, sessions

    def participant(self, participant_id: str, token: str | None) -> tuple[str, dict]:
        stored = self.store.participant(participant_id)
        if stored is None:
            raise NotFound(f"participant {participant_id!r} does not exist.")
        check_token(token, stored[1])
        return stored[0], stored[2]

    def media_of(self, participant_id: str, token: str | None, media_id: str) -> tuple[str, str]:
        """``(session_id, key)`` of one of the participant's opaque media ids."""
        self.participant(participant_id, token)
        found = self.store.participant_media(participant_id, media_id)
        if found is None:
            raise NotFound(f"participant {participant_id!r} has no media {media_id!r}.")
        return found

    def _hide(self, participant_id: str, config: dict, session_id: str, items: list) -> None:
        """Point the items' media URLs at opaque ids of the participant's media routes."""
        key = participant_key(self.store, participant_id, config)
        rows = []
        for item in items:
            for field in ("player_url", "media_url"):
                if field not in item:
                    continue
                hidden = item[field].split("/media/", 1)[1]
                media_key, _, name = hidden.partition("/")
                media_id = opaque_id(key, f"media/{session_id}/{media_key}")
                rows.append((media_id, session_id, media_key))
                shown = f"/api/participants/{participant_id}/media/{media_id}"
                item[field] = shown + (f"/{name}" if name else "")
        self.store.put_participant_media(participant_id, sorted(set(rows)))

    def _position(self, config: dict) -> tuple[int, int] | None:
        """The next (position, algorithm) of the interleaving, or None when all are done."""
        states = [self.manager.live(s) for s in config["sessions"]]
        seen = [0] * len(states)
        for position, algorithm in enumerate(config["order"]):
            seen[algorithm] += 1
            live = states[algorithm]
            if live.done_reason is None and live.n_answers < seen[algorithm]:
                return position, algorithm
        return None

    def next(self, participant_id: str, token: str | None) -> dict[str, Any]:
        """The participant's next step: a question, a final comparison, or done."""
        study_id, config = self.participant(participant_id, token)
        while True:
            found = self._position(config)
            if found is None:
                break
            position, algorithm = found
            session_id = config["sessions"][algorithm]
            query = self.manager.query(session_id)
            if not query["done"]:
                query.pop("progress", None)  # nothing that hints at the algorithm
                key = participant_key(self.store, participant_id, config)
                query["query_id"] = opaque_id(key, f"query/{session_id}/{query['query_id']}")
                query["number"] = position + 1
                self._hide(participant_id, config, session_id, query["options"])
                return {
                    "stage": "question",
                    "position": position + 1,
                    "total": len(config["order"]),
                    "query": query,
                }
        survey = self.store.survey(participant_id)
        for k, pair in enumerate(config["final_pairs"]):
            if f"final{k}" not in survey:
                options = []
                for label, algorithm in zip(("Robot 1", "Robot 2"), pair, strict=True):
                    session_id = config["sessions"][algorithm]
                    choice = self.manager.result(session_id, wait=True)["robot_choice"]
                    self._hide(participant_id, config, session_id, [choice])
                    options.append({"label": label, **choice})
                return {"stage": "final", "pair": k, "question": ITEM_FINAL, "options": options}
        return {"stage": "done", "study_id": study_id}

    def answer(self, participant_id: str, token: str | None, body: StudyAnswer) -> dict:
        """Record an answer and its survey items together."""
        _, config = self.participant(participant_id, token)
        found = self._position(config)
        if found is None:
            raise Conflict("every question of this study is answered.")
        position, algorithm = found
        session_id = config["sessions"][algorithm]
        query = self.manager.query(session_id)
        key = participant_key(self.store, participant_id, config)
        open_id = None if query["done"] else query["query_id"]
        if open_id is None or not hmac.compare_digest(
            opaque_id(key, f"query/{session_id}/{open_id}").encode(), body.query_id.encode()
        ):
            raise Conflict(
                f"query {body.query_id!r} is not the open question (it was answered, or "
                "another one is open); GET the next step."
            )
        item = {
            "position": position + 1,
            "algorithm": algorithm,
            "session_id": session_id,
            "query_id": body.query_id,
            "easy": body.easy,
            "distinguishable": body.distinguishable,
        }

        def survey_rows(payload: dict) -> list[tuple[str, tuple]]:
            item["seconds_to_answer"] = payload["seconds_to_answer"]
            return [self.store.survey_statement(participant_id, f"q{position + 1}", item)]

        self.manager.answer(session_id, open_id, body.answer, extra=survey_rows)
        return {"position": position + 1, "total": len(config["order"])}

    def final(self, participant_id: str, token: str | None, body: FinalRating) -> dict:
        """Record the final comparison of the current pair."""
        _, config = self.participant(participant_id, token)
        if self._position(config) is not None:
            raise Conflict("the final comparison comes after every question is answered.")
        survey = self.store.survey(participant_id)
        for k, pair in enumerate(config["final_pairs"]):
            if f"final{k}" not in survey:
                names = self.config(self.store.participant(participant_id)[0])["algorithms"]
                try:
                    self.store.put_survey(
                        participant_id,
                        f"final{k}",
                        {
                            "left": names[pair[0]]["name"],
                            "right": names[pair[1]]["name"],
                            "rating": body.rating,
                        },
                    )
                except sqlite3.IntegrityError:  # another request stored this rating first
                    raise Conflict(
                        f"final comparison {k + 1} was just answered; GET the next step."
                    ) from None
                return {"pair": k}
        raise Conflict("every final comparison is answered.")

    def dashboard(self, study_id: str, password: str | None, client: str = "") -> dict:
        """Participants with their progress (password required)."""
        config = self.authorized_config(study_id, password, client)
        listed = []
        for participant_id, p_config, created in self.store.participants(study_id):
            n_answers = sum(self.manager.live(s).n_answers for s in p_config["sessions"])
            survey = self.store.survey(participant_id)
            finished = all(f"final{k}" in survey for k in range(len(p_config["final_pairs"])))
            finished = finished and self._position(p_config) is None
            listed.append(
                {
                    "id": participant_id,
                    "created": created,
                    "n_answers": n_answers,
                    "finished": finished,
                }
            )
        return {"id": study_id, "config": config, "participants": listed}

    def export(self, study_id: str, password: str | None, client: str = "") -> dict:
        """Every response of every participant (password required)."""
        config = self.authorized_config(study_id, password, client)
        participants = []
        for participant_id, p_config, created in self.store.participants(study_id):
            sessions = {
                config["algorithms"][a]["name"]: self.manager.export(s)
                for a, s in enumerate(p_config["sessions"])
            }
            participants.append(
                {
                    "id": participant_id,
                    "created": created,
                    "order": [config["algorithms"][a]["name"] for a in p_config["order"]],
                    "survey": self.store.survey(participant_id),
                    "sessions": sessions,
                }
            )
        return {
            "study": {"id": study_id, **config},
            "items": {"easy": ITEM_EASY, "distinguishable": ITEM_DIFFERENCE, "final": ITEM_FINAL},
            "participants": participants,
        }


__all__ = ["Studies"]
