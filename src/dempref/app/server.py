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
while any is. Request bodies are validated by the pydantic models of the
routes (:mod:`dempref.app.routes`; strict types, finite numbers, bounded
sizes); every user error gets a 4xx with a message.
"""

import functools
import os
from pathlib import Path
from typing import Any

import anyio
from fastapi import FastAPI, Request
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse
from fastapi.staticfiles import StaticFiles

from dempref.app.errors import AppError, BadRequest
from dempref.app.routes import domains, media, sessions, study, uploads
from dempref.app.security import RateLimits, WebSecurity, check_trusted_proxies
from dempref.app.sessions import SessionManager
from dempref.app.store import Store
from dempref.app.teleop import TeleopManager
from dempref.errors import DemprefError
from dempref.util._checks import check_positive_int

STATIC = domains.STATIC
MAX_BODY = 1 << 20
"""Largest JSON body accepted (bytes)."""
MAX_UPLOAD = 64 << 20
"""Largest upload accepted (bytes)."""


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
    trusted_proxies: tuple[str, ...] = (),
    rate_limits: dict[str, tuple[int, float]] | None = None,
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
        trusted_proxies: addresses or networks of reverse proxies whose
            ``X-Forwarded-For`` and ``X-Forwarded-Proto`` are believed (``--trusted-proxy``);
            none by default: the client is the connection's peer.
        rate_limits: ``{name: (limit, window seconds)}`` replacing limits of
            :data:`dempref.app.security.LIMITS` (``session``, ``join``, ``study``,
            ``password``).
    """
    trusted = check_trusted_proxies(trusted_proxies)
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
    limits = RateLimits(manager.store, rate_limits)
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
    app.add_middleware(WebSecurity, allowed_hosts=allowed_hosts)
    if trusted:  # outermost: the client and scheme are the proxy's word before anything
        from uvicorn.middleware.proxy_headers import ProxyHeadersMiddleware

        app.add_middleware(ProxyHeadersMiddleware, trusted_hosts=list(trusted))

    @app.exception_handler(AppError)
    async def app_error(request: Request, exc: AppError) -> JSONResponse:
        headers = None if exc.retry_after is None else {"Retry-After": str(exc.retry_after)}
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

    # Pages, domains, sessions, media, uploads, then the study mode: the schema's order.
    app.include_router(domains.router(manager, default_domain=default_domain))
    app.mount("/static", StaticFiles(directory=STATIC), name="static")
    app.include_router(sessions.router(manager, heavy, counted, teleops, limits))
    app.include_router(media.router(manager, heavy))
    app.include_router(uploads.router(manager, heavy))
    app.include_router(study.router(manager, heavy, limits))
    _document_responses(app)
    return app


COMMON_ERRORS = (400, 413)
"""Statuses every operation can answer: a Host the server does not answer to (400, from
:class:`~dempref.app.security.WebSecurity`) and a body over the limit (413)."""


def _document_responses(app: FastAPI) -> None:
    """Complete the schema with what every operation can answer besides its own
    (:data:`COMMON_ERRORS`, 422, and 403 for a write from another origin), and make the
    422 body the one :func:`create_app`'s handler sends:
    ``{"detail": "<text>", "errors": [{"loc": [...], "msg": "..."}]}``."""
    from fastapi.openapi.utils import get_openapi

    from dempref.app.routes import ERROR_TEXTS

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
            schemas.setdefault(
                "ErrorBody",
                {
                    "title": "ErrorBody",
                    "type": "object",
                    "required": ["detail"],
                    "properties": {"detail": {"type": "string", "title": "Detail"}},
                },
            )
            error = {"application/json": {"schema": {"$ref": "#/components/schemas/ErrorBody"}}}
            invalid = {
                "application/json": {"schema": {"$ref": "#/components/schemas/HTTPValidationError"}}
            }
            for operations in schema.get("paths", {}).values():
                for method, operation in operations.items():
                    responses = operation.setdefault("responses", {})
                    codes = [*COMMON_ERRORS, *([] if method in ("get", "head") else [403])]
                    for code in codes:
                        responses.setdefault(
                            str(code), {"description": ERROR_TEXTS[code], "content": error}
                        )
                    responses.setdefault(
                        "422", {"description": "Validation Error", "content": invalid}
                    )
            schemas.setdefault("HTTPValidationError", {"type": "object"})
            app.openapi_schema = schema
        return app.openapi_schema

    app.openapi = openapi  # type: ignore[method-assign]


__all__ = ["BadRequest", "create_app"]
