"""Routes of a session: creation, resuming, demonstrations, live teleoperation, questions,
answers, the result and the export."""

import csv
import io
from collections.abc import Callable
from typing import Annotated, Any, Literal

import anyio
from fastapi import APIRouter, Query, Request
from fastapi.responses import JSONResponse, Response
from pydantic import BaseModel, BeforeValidator, Field

from dempref.app.config import Integer, SessionRequest, Strict, integral
from dempref.app.errors import Conflict
from dempref.app.facts import domain_facts
from dempref.app.routes import (
    SESSION_ERRORS,
    Heavy,
    authenticated_session,
    binary,
    errors,
    session_token,
)
from dempref.app.security import SESSION_LIMIT, RateLimits, client_address
from dempref.app.sessions import SessionManager
from dempref.app.teleop import MAX_REPEAT, TeleopManager


class SessionCreated(BaseModel):
    id: str
    token: str


class DemonstrationRequest(Strict):
    """One demonstration: parameters, per-step controls, or a trajectory of the query set."""

    params: list[float] | None = Field(None, max_length=10_000)
    controls: list[Annotated[list[float], Field(max_length=100)]] | None = Field(
        None, max_length=100_000
    )
    trajectory: Annotated[int, Field(ge=0), BeforeValidator(integral)] | None = None


class TeleopStepRequest(Strict):
    """One teleoperation request: an action held for ``repeat`` control steps."""

    action: list[float] = Field(min_length=1, max_length=100)
    repeat: Integer = Field(1, ge=1, le=MAX_REPEAT)


class MoreRequest(Strict):
    """How many more questions the person asks for, after the session ended."""

    questions: Integer = Field(5, ge=1, le=50)


class AnswerRequest(Strict):
    """An answer to the open query: 0 (A), 1 (B) or "about_equal"."""

    query_id: str = Field(max_length=100)
    answer: Annotated[Literal[0, 1, "about_equal"], BeforeValidator(integral)] = Field(
        description='0 (A), 1 (B) or "about_equal"'
    )


def router(
    manager: SessionManager,
    heavy: Heavy,
    counted: Callable[..., Any],
    teleops: TeleopManager,
    limits: RateLimits,
) -> APIRouter:
    """The routes of sessions (``counted`` runs a function as a person's work, in this
    thread; ``limits`` counts new sessions per client)."""
    routes = APIRouter()
    Session = authenticated_session(manager)

    @routes.post(
        "/api/sessions",
        status_code=201,
        response_model=SessionCreated,
        tags=["sessions"],
        responses=errors(404, 429),
    )
    def create_session(body: SessionRequest, request: Request, response: Response) -> dict:
        """Start a session; the token authorizes every other call on it (at most
        :data:`~dempref.app.security.SESSION_LIMIT` per client)."""
        who = client_address(request)
        limits.check(SESSION_LIMIT, who)
        session_id, token = manager.create(body.model_dump())
        limits.count(SESSION_LIMIT, who)
        response.headers["Cache-Control"] = "no-store"
        response.set_cookie(
            f"dempref_{session_id}", token, httponly=True, samesite="strict", path="/"
        )
        return {"id": session_id, "token": token}

    @routes.get("/api/sessions/{session_id}", tags=["sessions"], responses=SESSION_ERRORS)
    def get_session(session_id: Session) -> dict:
        """State: numbers of demonstrations and answers, current estimate, ``done``."""
        return manager.state(session_id)

    @routes.get(
        "/api/sessions/{session_id}/resume-link", tags=["sessions"], responses=SESSION_ERRORS
    )
    def resume_link(session_id: Session, request: Request, response: Response) -> dict:
        """A link that opens this session in another browser (it carries the token: share
        it only with yourself; never cached)."""
        response.headers["Cache-Control"] = "no-store"
        return {"url": f"/#/resume/{session_id}/{session_token(request, session_id)}"}

    @routes.post("/api/sessions/{session_id}/resume", tags=["sessions"], responses=SESSION_ERRORS)
    def resume(session_id: Session, request: Request, response: Response) -> dict:
        """Open the session in this browser: the token (``Authorization: Bearer``) becomes
        its cookie. Returns the session's state."""
        response.headers["Cache-Control"] = "no-store"
        response.set_cookie(
            f"dempref_{session_id}",
            session_token(request, session_id) or "",
            httponly=True,
            samesite="strict",
            path="/",
        )
        return manager.state(session_id)

    @routes.post(
        "/api/sessions/{session_id}/demonstrations",
        status_code=201,
        tags=["sessions"],
        responses=SESSION_ERRORS,
    )
    async def post_demonstration(session_id: Session, body: DemonstrationRequest) -> dict:
        """Add a demonstration (before the first answer); committed before the response."""
        return await heavy(
            manager.add_demonstration,
            session_id,
            params=body.params,
            controls=body.controls,
            trajectory=body.trajectory,
        )

    @routes.post(
        "/api/sessions/{session_id}/teleop",
        status_code=201,
        tags=["teleoperation"],
        responses={**SESSION_ERRORS, **errors(429)},
    )
    async def start_teleop(session_id: Session, request: Request) -> dict:
        """Start a live teleoperated episode (Lunar Lander, Fetch): the scene and first pose.

        Keep a demonstration by posting the per-step actions applied as ``controls``
        to ``/demonstrations``. The episode's steps are kept only while it is live (so
        that every server process can step it); it is forgotten when closed or idle. A
        client holds at most 8 live episodes (429), the server 32 (503); both say when
        to try again in ``Retry-After``.
        """
        who = client_address(request)

        def start() -> dict:
            config = manager.store.session(session_id).config
            name = config["domain"]
            if domain_facts(name).teleoperation != "server":
                raise Conflict(f"domain {name!r} has no live teleoperation on the server.")
            state = manager.state(session_id)
            if state["done"] or state["n_answers"]:
                raise Conflict(
                    "demonstrations come before the questions; this session is past them."
                )
            return teleops.start(session_id, name, manager.domain(name), client=who)

        return await heavy(start)

    @routes.post(
        "/api/sessions/{session_id}/teleop/{teleop_id}/step",
        tags=["teleoperation"],
        responses=SESSION_ERRORS,
    )
    def step_teleop(session_id: Session, teleop_id: str, body: TeleopStepRequest) -> dict:
        """Hold ``action`` for ``repeat`` control steps; the poses reached and ``done``."""
        return counted(teleops.step, session_id, teleop_id, body.action, body.repeat)

    @routes.delete(
        "/api/sessions/{session_id}/teleop/{teleop_id}",
        status_code=204,
        response_class=Response,
        tags=["teleoperation"],
        responses=SESSION_ERRORS,
    )
    def stop_teleop(session_id: Session, teleop_id: str) -> Response:
        """Close a live episode (it also closes itself after two idle minutes)."""
        teleops.stop(session_id, teleop_id)
        return Response(status_code=204)

    @routes.get("/api/sessions/{session_id}/gallery", tags=["sessions"], responses=SESSION_ERRORS)
    def gallery(session_id: Session, n: Annotated[int, Query(ge=1, le=24)] = 6) -> dict:
        """Random trajectories to pick a demonstration from (domains without teleoperation)."""
        return manager.gallery(session_id, n)

    @routes.get("/api/sessions/{session_id}/query", tags=["sessions"], responses=SESSION_ERRORS)
    async def get_query(session_id: Session) -> dict:
        """The open question, or ``{"done": true, "reason"}``; the same until it is answered."""
        if manager.query_ready(session_id):  # chosen already: a quick read
            return await anyio.to_thread.run_sync(manager.query, session_id)
        return await heavy(manager.query, session_id)

    @routes.post("/api/sessions/{session_id}/answers", tags=["sessions"], responses=SESSION_ERRORS)
    async def post_answer(session_id: Session, body: AnswerRequest) -> dict:
        """Answer the open question; committed before the response, next question chosen."""
        return await heavy(manager.answer, session_id, body.query_id, body.answer)

    @routes.post("/api/sessions/{session_id}/stop", tags=["sessions"], responses=SESSION_ERRORS)
    def stop(session_id: Session) -> dict:
        """The person stops; the session is finished."""
        return manager.stop(session_id)

    @routes.post("/api/sessions/{session_id}/more", tags=["sessions"], responses=SESSION_ERRORS)
    def ask_more(session_id: Session, body: MoreRequest) -> dict:
        """After the session ended (the stopping rule, the limit, or the person's stop):
        ask ``questions`` more, without the stopping rule. The request and why the
        session had ended are stored in its log. Returns the session's state."""
        return manager.more(session_id, body.questions)

    @routes.get("/api/sessions/{session_id}/result", tags=["sessions"], responses=SESSION_ERRORS)
    async def result(session_id: Session, wait: bool = False) -> dict:
        """Learned weights with uncertainty and the trajectory the robot would now choose:
        the best of the query set at once, with ``robot_choice.optimizing``
        (``{"fraction"}`` of the optimizer's budget spent) while the trajectory optimized
        over the controls is computed (``?wait=true``: wait for it); poll
        ``/result/choice`` for it."""
        return await heavy(manager.result, session_id, wait=wait)

    @routes.get(
        "/api/sessions/{session_id}/result/choice", tags=["sessions"], responses=SESSION_ERRORS
    )
    async def result_choice(session_id: Session) -> dict:
        """The trajectory the robot would now choose, as in ``/result`` (cheap: poll it while
        ``optimizing`` is set; it then becomes null and the trajectory the optimized one)."""
        # Not a person's heavy work: a poll must not hold up the work done ahead of time.
        return await anyio.to_thread.run_sync(manager.robot_choice, session_id)

    @routes.get(
        "/api/sessions/{session_id}/result/weights.png",
        tags=["sessions"],
        response_class=Response,
        responses={**binary("image/png", description="The plot (PNG)."), **SESSION_ERRORS},
    )
    async def weights_plot(session_id: Session) -> Response:
        """A plot of the belief: the weight samples of each feature."""
        return Response(await heavy(manager.weights_plot, session_id), media_type="image/png")

    @routes.get(
        "/api/sessions/{session_id}/result/reward.png",
        tags=["sessions"],
        response_class=Response,
        responses={**binary("image/png", description="The plot (PNG)."), **SESSION_ERRORS},
    )
    async def reward_plot(session_id: Session) -> Response:
        """A plot of the learned reward along each feature (the others at their medians,
        with a band over the belief) and over the two that matter most."""
        return Response(await heavy(manager.reward_plot, session_id), media_type="image/png")

    @routes.get(
        "/api/sessions/{session_id}/export",
        tags=["sessions"],
        response_class=Response,
        responses={
            200: {
                "description": "The session as JSON (`format=json`), or one table as CSV.",
                "content": {
                    "application/json": {"schema": {"type": "object"}},
                    "text/csv": {"schema": {"type": "string"}},
                },
            },
            **SESSION_ERRORS,
        },
    )
    def export(
        session_id: Session,
        format: Literal["json", "csv"] = "json",  # noqa: A002 - the query parameter's name
        part: Literal["queries", "demonstrations", "samples"] = "queries",
    ) -> Response:
        """Everything as JSON, or one table (queries, demonstrations, samples) as CSV."""
        data = manager.export(session_id)
        if format == "json":
            return JSONResponse(
                data,
                headers={"Content-Disposition": f'attachment; filename="{session_id}.json"'},
            )
        return Response(
            export_csv(data, part),
            media_type="text/csv",
            headers={"Content-Disposition": f'attachment; filename="{session_id}-{part}.csv"'},
        )

    return routes


def export_csv(data: dict[str, Any], part: str) -> str:
    """One table of a session's export (``queries``, ``demonstrations``, ``samples``) as CSV."""
    names = data["feature_names"]
    out = io.StringIO()
    writer = csv.writer(out)
    if part == "queries":
        writer.writerow(
            ["number", "query_id", "index", "option_a", "option_b", "answer", "value", "cost",
             "shown_at", "answered_at", "seconds_to_answer"]
            + [f"a_{n}" for n in names]
            + [f"b_{n}" for n in names]
        )  # fmt: skip
        for q in data["queries"]:
            writer.writerow(
                [q["number"], q["query_id"], q["index"], q["options"][0], q["options"][1],
                 q["answer_label"], q["value"], q["cost"], q["shown_at"], q["answered_at"],
                 q["seconds_to_answer"]]
                + q["features"][0]
                + q["features"][1]
            )  # fmt: skip
    elif part == "demonstrations":
        writer.writerow(["seq", "source", "created"] + names)
        for d in data["demonstrations"]:
            writer.writerow([d["seq"], d["source"], d["created"]] + d["features"])
    else:
        writer.writerow(["sample"] + data["belief_names"])
        for i, w in enumerate(data["belief_samples"]):
            writer.writerow([i] + w)
    return out.getvalue()
