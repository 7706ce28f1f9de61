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
"""

import re
from collections.abc import Awaitable, Callable
from typing import Annotated, Any

from fastapi import Depends, Request

from dempref.app.errors import NotFound
from dempref.app.sessions import SessionManager

Heavy = Callable[..., Awaitable[Any]]
"""``await heavy(function, *args, **kwargs)``: ``function`` run in a compute thread."""

SESSION_ID = re.compile(r"^[0-9a-f]{16}$")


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
