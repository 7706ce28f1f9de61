"""Routes of the animations of a session's trajectories: player metadata and files."""

import functools
import re
from typing import Any

import anyio
from fastapi import APIRouter
from fastapi.responses import Response

from dempref.app.errors import NotFound
from dempref.app.routes import SESSION_ERRORS, Heavy, authenticated_session, binary
from dempref.app.sessions import SessionManager

MEDIA_KEY = re.compile(r"^[tdr][0-9]{1,9}$")
MEDIA_FILES = {
    "strip.jpg": ("strip", "image/jpeg"),
    "animation.gif": ("gif", "image/gif"),
    "animation.mp4": ("mp4", "video/mp4"),
}
MEDIA_REPLY = binary(
    "image/jpeg",
    "image/gif",
    "video/mp4",
    "video/webm",
    description="The file: a strip of frames (JPEG), the animation as GIF or MP4 (an "
    "uploaded set's own file, GIF, MP4 or WebM, under either animation name).",
)
"""The 200 reply of a media file route."""


def check_key(key: str) -> None:
    """Raise :class:`NotFound` unless ``key`` names a trajectory (``t``, ``d``, ``r`` + digits)."""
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
    heavy: Heavy, manager: SessionManager, session_id: str, key: str, name: str
) -> Response:
    """The stored (or freshly rendered) media file ``name`` of ``key``, with its type."""
    check_key(key)
    if name not in MEDIA_FILES:
        raise NotFound(f"media file {name!r} does not exist; use {', '.join(MEDIA_FILES)}.")
    kind, media_type = MEDIA_FILES[name]
    data, meta = await heavy(manager.media, session_id, key, kind)
    return Response(
        data,
        media_type=meta.get("content_type", media_type),
        headers={"Cache-Control": "private, max-age=3600"},
    )


MEDIA_THREADS = 16
"""Media requests served at once. They are a person's work (work ahead of time waits for
them) but mostly wait for the GL thread's frames, so they do not take the compute threads
that answers and questions need: a gallery of six animations rendering no longer holds
up the first question behind it."""


def media_runner(manager: SessionManager) -> Heavy:
    """``await run(function, *args)``: ``function`` in a media thread, as a person's work."""
    limiter = anyio.CapacityLimiter(MEDIA_THREADS)

    def counted(function: Any, *args: Any) -> Any:
        with manager.priority.foreground():
            return function(*args)

    async def run(function: Any, *args: Any) -> Any:
        return await anyio.to_thread.run_sync(
            functools.partial(counted, function, *args), limiter=limiter
        )

    return run


def router(manager: SessionManager, heavy: Heavy) -> APIRouter:
    """The media routes of sessions (``heavy`` is not used for them: see
    :func:`media_runner`)."""
    routes = APIRouter()
    Session = authenticated_session(manager)
    heavy = media_runner(manager)

    @routes.get("/api/sessions/{session_id}/media/{key}", tags=["media"], responses=SESSION_ERRORS)
    async def media_meta(session_id: Session, key: str) -> dict:
        """Player metadata of an animation (rendered on first use), with its file URLs."""
        check_key(key)
        meta = await heavy(manager.player, session_id, key)
        return player_links(meta, f"/api/sessions/{session_id}/media/{key}")

    @routes.get(
        "/api/sessions/{session_id}/media/{key}/{name}",
        tags=["media"],
        response_class=Response,
        responses={**MEDIA_REPLY, **SESSION_ERRORS},
    )
    async def media_file(session_id: Session, key: str, name: str) -> Response:
        """An animation from the store: ``strip.jpg``, ``animation.gif`` or ``animation.mp4``."""
        return await media_response(heavy, manager, session_id, key, name)

    return routes
