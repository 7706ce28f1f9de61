"""The HTTP app: JSON API, media from the store, and the browser front end.

:func:`create_app` builds a FastAPI app over a :class:`~dempref.app.store.Store`;
``dempref serve`` runs it with uvicorn on 127.0.0.1. The OpenAPI schema is at
``/openapi.json`` and the interactive docs at ``/docs``.

Authentication: ``POST /api/sessions`` returns a token; every other call on
that session needs ``Authorization: Bearer <token>``, or the cookie the
browser got with it. ``GET /api/sessions/{id}/resume-link`` gives a link that
carries the token, to continue the session in another browser (its page
posts the token to ``/api/sessions/{id}/resume``, which sets the cookie).

Heavy requests (belief updates, query search, renders) run in worker threads,
at most ``compute_threads`` at once, and are counted as a person's work in
progress: work done ahead of time (:mod:`dempref.app.speculation`) waits
while any is. Request bodies are validated by the pydantic models
below (strict types, finite numbers, bounded sizes); every user error gets a
4xx with a message.
"""

import csv
import functools
import io
import os
import re
from pathlib import Path
from typing import Annotated, Any, Literal

import anyio
from fastapi import Depends, FastAPI, File, Form, Query, Request, UploadFile
from fastapi.exceptions import RequestValidationError
from fastapi.responses import FileResponse, JSONResponse, Response
from fastapi.staticfiles import StaticFiles
from pydantic import BaseModel, ConfigDict, Field, StrictInt, StrictStr

from dempref._checks import check_positive_int
from dempref.app.security import TooManyRequests, WebSecurity
from dempref.app.sessions import (
    DEFAULT_COST,
    SERVER_TELEOP_DOMAINS,
    TELEOP_DOMAINS,
    AppError,
    BadRequest,
    Conflict,
    NotFound,
    SessionManager,
)
from dempref.app.store import Store
from dempref.app.teleop import MAX_REPEAT, TeleopManager
from dempref.errors import DemprefError

STATIC = Path(__file__).parent / "static"
MAX_BODY = 1 << 20
"""Largest JSON body accepted (bytes)."""
MAX_UPLOAD = 64 << 20
"""Largest upload accepted (bytes)."""
SESSION_ID = re.compile(r"^[0-9a-f]{16}$")
MEDIA_KEY = re.compile(r"^[tdr][0-9]{1,9}$")
MEDIA_FILES = {
    "strip.jpg": ("strip", "image/jpeg"),
    "animation.gif": ("gif", "image/gif"),
    "animation.mp4": ("mp4", "video/mp4"),
}


class Strict(BaseModel):
    """Request bodies: no unknown fields, no type coercion, no NaN or infinity."""

    model_config = ConfigDict(extra="forbid", strict=True, allow_inf_nan=False)


class SessionRequest(Strict):
    """A new session."""

    domain: str = Field("driver", max_length=80, description="domain name or 'upload:<set id>'")
    query_type: Literal["weak", "strict"] = "weak"
    acquisition: Literal["information", "volume", "random"] = "information"
    max_queries: int = Field(20, ge=1, le=500)
    cost: float | None = Field(
        None,
        ge=0.0,
        le=100.0,
        description="epsilon of the query cost (bits); default the domain's tuned value",
    )
    cost_kind: Literal["constant", "interpretability"] = "constant"
    demo_likelihood: Literal["normalized", "paper"] = Field(
        "normalized",
        description="compare a demonstration with the query set's trajectories, or the "
        "paper's unnormalized term",
    )
    beta_demo: float | None = Field(
        None, ge=0.0, le=1000.0, description="rationality of demonstrations; null: the default"
    )


class SessionCreated(BaseModel):
    id: str
    token: str


class PreparationRequest(Strict):
    """The query set a session would use, to build before the session starts."""

    domain: str = Field("driver", max_length=80, description="domain name or 'upload:<set id>'")


class DemonstrationRequest(Strict):
    """One demonstration: parameters, per-step controls, or a trajectory of the query set."""

    params: list[float] | None = Field(None, max_length=10_000)
    controls: list[Annotated[list[float], Field(max_length=100)]] | None = Field(
        None, max_length=100_000
    )
    trajectory: int | None = Field(None, ge=0)


class TeleopStepRequest(Strict):
    """One teleoperation request: an action held for ``repeat`` control steps."""

    action: list[float] = Field(min_length=1, max_length=100)
    repeat: int = Field(1, ge=1, le=MAX_REPEAT)


class AnswerRequest(Strict):
    """An answer to the open query: 0 (A), 1 (B) or "about_equal"."""

    query_id: str = Field(max_length=100)
    answer: StrictInt | StrictStr = Field(description='0 (A), 1 (B) or "about_equal"')


class _BodyLimit:
    """ASGI middleware: refuse bodies over the limit with 413, declared or streamed."""

    def __init__(self, app: Any, max_body: int, max_upload: int) -> None:
        self.app = app
        self.max_body = max_body
        self.max_upload = max_upload

    async def __call__(self, scope: dict, receive: Any, send: Any) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        limit = self.max_upload if scope["path"] == "/api/trajectory-sets" else self.max_body
        headers = dict(scope.get("headers") or [])
        declared = headers.get(b"content-length")
        if declared is not None and (not declared.isdigit() or int(declared) > limit):
            await _too_large(send, limit)
            return
        seen = 0
        started = False

        async def limited() -> dict:
            nonlocal seen
            message = await receive()
            if message["type"] == "http.request":
                seen += len(message.get("body", b""))
                if seen > limit:
                    raise _TooLarge()
            return message

        async def guarded(message: dict) -> None:
            # The body parser turns our _TooLarge into its own 400: once over the limit,
            # the app's answer is dropped and the 413 is sent instead.
            nonlocal started
            if seen > limit:
                return
            started = started or message["type"] == "http.response.start"
            await send(message)

        try:
            await self.app(scope, limited, guarded)
        except _TooLarge:
            pass
        if seen > limit and not started:
            await _too_large(send, limit)


class _TooLarge(Exception):
    pass


async def _too_large(send: Any, limit: int) -> None:
    body = f'{{"detail": "request body is larger than {limit} bytes"}}'.encode()
    await send(
        {
            "type": "http.response.start",
            "status": 413,
            "headers": [(b"content-type", b"application/json")],
        }
    )
    await send({"type": "http.response.body", "body": body})


def _token(request: Request, session_id: str) -> str | None:
    header = request.headers.get("authorization", "")
    if header.lower().startswith("bearer "):
        return header[7:].strip()
    return request.cookies.get(f"dempref_{session_id}")


def create_app(
    db: str | Path = "dempref.sqlite",
    *,
    manager: SessionManager | None = None,
    n_queries: int = 100_000,
    sim_queries: int = 2000,
    query_seed: int = 0,
    cache_dir: str | Path | None = None,
    prerender: bool = True,
    default_domain: str = "driver",
    max_upload: int = MAX_UPLOAD,
    compute_threads: int | None = None,
    selection_threads: int | None = None,
    allowed_hosts: tuple[str, ...] = (),
) -> FastAPI:
    """The web app over the SQLite file ``db``.

    Args:
        db: the database file (created if missing).
        manager: an existing session manager (then ``db`` and the query-set
            arguments are ignored).
        n_queries: size of a domain's query set for new sessions.
        sim_queries: at most this many for simulator domains (slow rollouts).
        query_seed: seed of the query sets.
        cache_dir: cache of generated query sets.
        prerender: render animations in the background once a query is chosen.
        default_domain: the domain the start page proposes.
        max_upload: largest trajectory-set upload in bytes.
        compute_threads: requests doing heavy work (belief updates, query
            search, rendering, trajectory optimization) at once; default the
            number of CPUs. The others wait without holding a worker thread,
            so cheap requests (the open question, state) stay fast under load.
        selection_threads: threads one query selection may use; default the
            number of CPUs, at most 4 (with ``manager``, the manager's is used).
        allowed_hosts: ``Host`` names served besides ``localhost``, ``127.0.0.1``
            and ``::1`` (:mod:`dempref.app.security`): the bound host and any
            ``--allowed-host``.
    """
    from dempref.app import study

    if manager is None:
        manager = SessionManager(
            Store(db),
            n_queries=n_queries,
            sim_queries=sim_queries,
            query_seed=query_seed,
            cache_dir=cache_dir,
            prerender=prerender,
            selection_threads=selection_threads,
        )
    app = FastAPI(
        title="dempref",
        description="Teach a robot what you want: demonstrations and easy preference questions.",
        version="0.1.0",
    )
    app.state.manager = manager
    teleops = TeleopManager(store=manager.store, domains=manager.domain)
    app.state.teleop = teleops
    limiter = anyio.CapacityLimiter(
        os.cpu_count() or 2
        if compute_threads is None
        else check_positive_int("compute_threads", compute_threads)
    )

    def counted(function: Any, *args: Any, **kwargs: Any) -> Any:
        with manager.priority.foreground():
            return function(*args, **kwargs)

    async def heavy(function: Any, *args: Any, **kwargs: Any) -> Any:
        return await anyio.to_thread.run_sync(
            functools.partial(counted, function, *args, **kwargs), limiter=limiter
        )

    app.add_middleware(_BodyLimit, max_body=MAX_BODY, max_upload=max_upload)
    app.add_middleware(WebSecurity, allowed_hosts=allowed_hosts)  # outermost: runs first

    @app.exception_handler(AppError)
    async def app_error(request: Request, exc: AppError) -> JSONResponse:
        headers = (
            {"Retry-After": str(exc.retry_after)} if isinstance(exc, TooManyRequests) else None
        )
        return JSONResponse({"detail": exc.message}, status_code=exc.status, headers=headers)

    @app.exception_handler(DemprefError)
    async def dempref_error(request: Request, exc: DemprefError) -> JSONResponse:
        return JSONResponse({"detail": str(exc)}, status_code=400)

    @app.exception_handler(RequestValidationError)
    async def invalid(request: Request, exc: RequestValidationError) -> JSONResponse:
        # Only location and message: the offending input may hold NaN, which JSON cannot carry.
        errors = [
            {"loc": [str(p) for p in e.get("loc", ())], "msg": str(e.get("msg", ""))}
            for e in exc.errors()
        ]
        text = "; ".join(f"{'.'.join(e['loc'])}: {e['msg']}" for e in errors)
        return JSONResponse({"detail": text or "invalid request", "errors": errors}, 422)

    def session(session_id: str, request: Request) -> str:
        if not SESSION_ID.match(session_id):
            raise NotFound(f"session {session_id!r} does not exist.")
        manager.authenticate(session_id, _token(request, session_id))
        return session_id

    Session = Annotated[str, Depends(session)]

    # ----- pages ---------------------------------------------------------------------------
    @app.get("/", include_in_schema=False)
    def index() -> FileResponse:
        return FileResponse(STATIC / "index.html", headers={"Cache-Control": "no-cache"})

    @app.get("/favicon.ico", include_in_schema=False)
    def favicon() -> Response:
        return Response(status_code=204)

    app.mount("/static", StaticFiles(directory=STATIC), name="static")

    @app.get("/api/domains", tags=["domains"])
    def domains() -> dict:
        """The domains a session can use, the default first, with each one's default cost
        of a question and whether its query set is built."""
        listed = sorted(manager.domains, key=lambda n: (n != default_domain, n))
        ready = {}
        for name in listed:
            found = manager.resources.preparation(manager.check_config({"domain": name}))
            ready[name] = bool(found and found.status()["ready"])
        return {
            "default": default_domain,
            "domains": listed,
            "teleoperation": [*TELEOP_DOMAINS, *SERVER_TELEOP_DOMAINS],
            "default_costs": {name: DEFAULT_COST.get(name, 0.0) for name in listed},
            "ready": ready,
        }

    @app.post("/api/preparations", status_code=202, tags=["domains"])
    def prepare(body: PreparationRequest) -> dict:
        """Start building the query set of a domain (if it is not built or being built);
        its progress: ``ready``, ``fraction``, ``eta_seconds``. Poll with the same call."""
        return manager.prepare(body.model_dump()).status()

    # ----- sessions ------------------------------------------------------------------------
    @app.post("/api/sessions", status_code=201, response_model=SessionCreated, tags=["sessions"])
    def create_session(body: SessionRequest, response: Response) -> dict:
        """Start a session; the token authorizes every other call on it."""
        session_id, token = manager.create(body.model_dump())
        response.set_cookie(
            f"dempref_{session_id}", token, httponly=True, samesite="strict", path="/"
        )
        return {"id": session_id, "token": token}

    @app.get("/api/sessions/{session_id}", tags=["sessions"])
    def get_session(session_id: Session) -> dict:
        """State: numbers of demonstrations and answers, current estimate, ``done``."""
        return manager.state(session_id)

    @app.get("/api/sessions/{session_id}/resume-link", tags=["sessions"])
    def resume_link(session_id: Session, request: Request) -> dict:
        """A link that opens this session in another browser (it carries the token: share
        it only with yourself)."""
        return {"url": f"/#/resume/{session_id}/{_token(request, session_id)}"}

    @app.post("/api/sessions/{session_id}/resume", tags=["sessions"])
    def resume(session_id: Session, request: Request, response: Response) -> dict:
        """Open the session in this browser: the token (``Authorization: Bearer``) becomes
        its cookie. Returns the session's state."""
        response.set_cookie(
            f"dempref_{session_id}",
            _token(request, session_id) or "",
            httponly=True,
            samesite="strict",
            path="/",
        )
        return manager.state(session_id)

    @app.post("/api/sessions/{session_id}/demonstrations", status_code=201, tags=["sessions"])
    async def post_demonstration(session_id: Session, body: DemonstrationRequest) -> dict:
        """Add a demonstration (before the first answer); committed before the response."""
        return await heavy(
            manager.add_demonstration,
            session_id,
            params=body.params,
            controls=body.controls,
            trajectory=body.trajectory,
        )

    @app.post("/api/sessions/{session_id}/teleop", status_code=201, tags=["teleoperation"])
    async def start_teleop(session_id: Session) -> dict:
        """Start a live teleoperated episode (Lunar Lander, Fetch): the scene and first pose.

        Keep a demonstration by posting the per-step actions applied as ``controls``
        to ``/demonstrations``. The episode's steps are kept only while it is live (so
        that every server process can step it); it is forgotten when closed or idle.
        """

        def start() -> dict:
            config = manager.store.session(session_id).config
            name = config["domain"]
            if name not in SERVER_TELEOP_DOMAINS:
                raise Conflict(f"domain {name!r} has no live teleoperation on the server.")
            state = manager.state(session_id)
            if state["done"] or state["n_answers"]:
                raise Conflict(
                    "demonstrations come before the questions; this session is past them."
                )
            return teleops.start(session_id, name, manager.domain(name))

        return await heavy(start)

    @app.post("/api/sessions/{session_id}/teleop/{teleop_id}/step", tags=["teleoperation"])
    def step_teleop(session_id: Session, teleop_id: str, body: TeleopStepRequest) -> dict:
        """Hold ``action`` for ``repeat`` control steps; the poses reached and ``done``."""
        return counted(teleops.step, session_id, teleop_id, body.action, body.repeat)

    @app.delete(
        "/api/sessions/{session_id}/teleop/{teleop_id}", status_code=204, tags=["teleoperation"]
    )
    def stop_teleop(session_id: Session, teleop_id: str) -> Response:
        """Close a live episode (it also closes itself after two idle minutes)."""
        teleops.stop(session_id, teleop_id)
        return Response(status_code=204)

    @app.get("/api/sessions/{session_id}/gallery", tags=["sessions"])
    def gallery(session_id: Session, n: Annotated[int, Query(ge=1, le=24)] = 6) -> dict:
        """Random trajectories to pick a demonstration from (domains without teleoperation)."""
        return manager.gallery(session_id, n)

    @app.get("/api/sessions/{session_id}/query", tags=["sessions"])
    async def get_query(session_id: Session) -> dict:
        """The open question, or ``{"done": true, "reason"}``; the same until it is answered."""
        if manager.query_ready(session_id):  # chosen already: a quick read
            return await anyio.to_thread.run_sync(manager.query, session_id)
        return await heavy(manager.query, session_id)

    @app.post("/api/sessions/{session_id}/answers", tags=["sessions"])
    async def post_answer(session_id: Session, body: AnswerRequest) -> dict:
        """Answer the open question; committed before the response, next question chosen."""
        return await heavy(manager.answer, session_id, body.query_id, body.answer)

    @app.post("/api/sessions/{session_id}/stop", tags=["sessions"])
    def stop(session_id: Session) -> dict:
        """The person stops; the session is finished."""
        return manager.stop(session_id)

    @app.get("/api/sessions/{session_id}/result", tags=["sessions"])
    async def result(session_id: Session) -> dict:
        """Learned weights with uncertainty and the trajectory the robot would now choose."""
        return await heavy(manager.result, session_id)

    @app.get("/api/sessions/{session_id}/result/weights.png", tags=["sessions"])
    async def weights_plot(session_id: Session) -> Response:
        """A plot of the belief: the weight samples of each feature."""
        return Response(await heavy(manager.weights_plot, session_id), media_type="image/png")

    @app.get("/api/sessions/{session_id}/export", tags=["sessions"])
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
            _csv(data, part),
            media_type="text/csv",
            headers={"Content-Disposition": f'attachment; filename="{session_id}-{part}.csv"'},
        )

    @app.get("/api/sessions/{session_id}/media/{key}", tags=["media"])
    async def media_meta(session_id: Session, key: str) -> dict:
        """Player metadata of an animation (rendered on first use), with its file URLs."""
        _check_key(key)
        meta = await heavy(manager.player, session_id, key)
        return player_links(meta, f"/api/sessions/{session_id}/media/{key}")

    @app.get("/api/sessions/{session_id}/media/{key}/{name}", tags=["media"])
    async def media_file(session_id: Session, key: str, name: str) -> Response:
        """An animation from the store: ``strip.jpg``, ``animation.gif`` or ``animation.mp4``."""
        return await media_response(heavy, manager, session_id, key, name)

    # ----- uploaded trajectory sets ------------------------------------------------------------
    @app.post("/api/trajectory-sets", status_code=201, tags=["trajectory sets"])
    async def upload(
        features: Annotated[UploadFile, File(description=".npz with 'features' (N, d)")],
        media: Annotated[list[UploadFile], File(description="one GIF or video per trajectory")],
        names: Annotated[str | None, Form(max_length=2000)] = None,
    ) -> dict:
        """Upload a trajectory set: features and one animation per trajectory, in order.

        A session then uses it with ``"domain": "upload:<id>"``.
        """
        from dempref.app.uploads import store_trajectory_set

        blobs = [(m.filename or "", await m.read()) for m in media]
        archive = await features.read()
        set_id = await heavy(store_trajectory_set, manager.store, archive, blobs, names)
        return {"id": set_id, "domain": f"upload:{set_id}"}

    study.add_routes(app, manager, heavy)
    _document_validation_errors(app)
    return app


def _document_validation_errors(app: FastAPI) -> None:
    """Make the schema's 422 body the one :func:`create_app`'s handler sends:
    ``{"detail": "<text>", "errors": [{"loc": [...], "msg": "..."}]}``."""
    from fastapi.openapi.utils import get_openapi

    def openapi() -> dict[str, Any]:
        if app.openapi_schema is None:
            schema = get_openapi(
                title=app.title, version=app.version, description=app.description, routes=app.routes
            )
            schemas = schema.get("components", {}).get("schemas", {})
            if "HTTPValidationError" in schemas:
                schemas["HTTPValidationError"] = {
                    "title": "HTTPValidationError",
                    "type": "object",
                    "required": ["detail"],
                    "properties": {
                        "detail": {"type": "string"},
                        "errors": {
                            "type": "array",
                            "items": {
                                "type": "object",
                                "properties": {
                                    "loc": {"type": "array", "items": {"type": "string"}},
                                    "msg": {"type": "string"},
                                },
                            },
                        },
                    },
                }
            app.openapi_schema = schema
        return app.openapi_schema

    app.openapi = openapi  # type: ignore[method-assign]


def _check_key(key: str) -> None:
    if not MEDIA_KEY.match(key):
        raise NotFound(f"media {key!r} does not exist.")


def player_links(meta: dict[str, Any], base: str) -> dict[str, Any]:
    """Player metadata with the URLs of its files under ``base``."""
    return {
        **meta,
        "strip_url": f"{base}/strip.jpg",
        "gif_url": f"{base}/animation.gif",
        "mp4_url": f"{base}/animation.mp4",
    }


async def media_response(
    heavy: Any, manager: SessionManager, session_id: str, key: str, name: str
) -> Response:
    """The stored (or freshly rendered) media file ``name`` of ``key``, with its type."""
    _check_key(key)
    if name not in MEDIA_FILES:
        raise NotFound(f"media file {name!r} does not exist; use {', '.join(MEDIA_FILES)}.")
    kind, media_type = MEDIA_FILES[name]
    data, meta = await heavy(manager.media, session_id, key, kind)
    return Response(
        data,
        media_type=meta.get("content_type", media_type),
        headers={"Cache-Control": "private, max-age=3600"},
    )


def _csv(data: dict[str, Any], part: str) -> str:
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
        writer.writerow(["sample"] + names)
        for i, w in enumerate(data["belief_samples"]):
            writer.writerow([i] + w)
    return out.getvalue()


__all__ = ["BadRequest", "create_app"]
