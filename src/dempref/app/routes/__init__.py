"""The HTTP routes of the app, one module per area; :func:`dempref.app.server.create_app`
includes them in this order.

- :mod:`~dempref.app.routes.domains`: the page, the domains and their query sets;
- :mod:`~dempref.app.routes.sessions`: a session's demonstrations, teleoperation,
  questions, answers, result and export;
- :mod:`~dempref.app.routes.media`: the animations of a session's trajectories;
- :mod:`~dempref.app.routes.uploads`: uploaded trajectory sets;
- :mod:`dempref.app.study`: the user-study mode.

Each module's ``router`` takes the :class:`~dempref.app.sessions.SessionManager`
and ``heavy``, which runs a function in the compute threads as a person's work
(:func:`~dempref.app.server.create_app`).

Every status code an operation can answer is in the OpenAPI schema: the ones
every operation can give (400, 413, 422; 403 for a cross-origin write) are
added by :func:`~dempref.app.server.create_app`, the others each route states
with :func:`errors`; replies that are not JSON (PNG, CSV, media files) declare
their types with :func:`binary`.
"""

import re
from collections.abc import Awaitable, Callable
from typing import Annotated, Any

from fastapi import Depends, Request
from pydantic import BaseModel

from dempref.app.errors import NotFound
from dempref.app.sessions import SessionManager


class ErrorBody(BaseModel):
    """Every refusal: one sentence a person can act on."""

    detail: str


ERROR_TEXTS = {
    400: "Refused: a value the server cannot use (the message says which and why), or a "
    "Host header the server does not answer to.",
    403: "Refused: the token is missing or opens another session, a wrong experimenter "
    "password, or a state-changing request from another origin.",
    404: "No such session, study, participant, episode, trajectory set or media.",
    409: "The request does not fit the state: a stale or answered question, a finished "
    "session, demonstrations after the questions, a live episode that ended.",
    413: "The body, or the features archive of an upload, is larger than accepted.",
    429: "Too many attempts from this client in the window; `Retry-After` says when to try again.",
    503: "Something the request needs cannot be made now (an animation that failed to "
    "render, every live teleoperation episode taken); `Retry-After` says when to try again "
    "where that is known.",
}
"""What each error status means, as the schema says it."""

_RETRY_AFTER = {
    "Retry-After": {
        "description": "Seconds until the request may succeed.",
        "schema": {"type": "integer", "minimum": 1},
    }
}


def errors(*codes: int) -> dict[int | str, dict[str, Any]]:
    """The ``responses`` of a route for the error ``codes`` it can answer (their body is
    :class:`ErrorBody`; 429 carries ``Retry-After``)."""
    documented: dict[int | str, dict[str, Any]] = {}
    for code in codes:
        entry: dict[str, Any] = {"model": ErrorBody, "description": ERROR_TEXTS[code]}
        if code == 429:
            entry["headers"] = _RETRY_AFTER
        documented[code] = entry
    return documented


def binary(*media_types: str, description: str) -> dict[int | str, dict[str, Any]]:
    """The 200 ``responses`` entry of a route whose reply is a file of ``media_types``."""
    schema = {"type": "string", "format": "binary"}
    return {
        200: {
            "description": description,
            "content": {media_type: {"schema": schema} for media_type in media_types},
        }
    }


Heavy = Callable[..., Awaitable[Any]]
"""``await heavy(function, *args, **kwargs)``: ``function`` run in a compute thread."""

SESSION_ID = re.compile(r"^[0-9a-f]{16}$")

SESSION_ERRORS = errors(403, 404, 409, 503)
"""What every route of a session can answer besides its own: the token (403), the session
(404), its state (409), an animation or resource not made (503)."""


def session_token(request: Request, session_id: str) -> str | None:
    """The session's token: ``Authorization: Bearer <token>``, else the session's cookie."""
    header = request.headers.get("authorization", "")
    if header.lower().startswith("bearer "):
        return header[7:].strip()
    return request.cookies.get(f"dempref_{session_id}")


def authenticated_session(manager: SessionManager) -> Any:
    """The path parameter ``session_id``, checked to be a session the request may open."""

    def session(session_id: str, request: Request) -> str:
        if not SESSION_ID.match(session_id):
            raise NotFound(f"session {session_id!r} does not exist.")
        manager.authenticate(session_id, session_token(request, session_id))
        return session_id

    return Annotated[str, Depends(session)]
