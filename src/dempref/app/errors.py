"""Errors of the app with their HTTP status; the message is shown to the person."""

from __future__ import annotations

from dempref.errors import DemprefError


class AppError(DemprefError):
    """An error with an HTTP status, raised by the session logic."""

    status = 400

    def __init__(self, message: str, *, retry_after: float | None = None) -> None:
        super().__init__(message)
        self.message = message
        self.retry_after = None if retry_after is None else max(1, int(retry_after + 0.999))
        """Whole seconds for the ``Retry-After`` header (429, 503), or ``None``."""


class BadRequest(AppError, ValueError):
    """The request is well-formed but its values are not acceptable (400)."""


class NotFound(AppError):
    """No such session, study, participant or media (404)."""

    status = 404


class Forbidden(AppError):
    """The token is missing or belongs to someone else (403)."""

    status = 403


class Conflict(AppError):
    """The request does not fit the session's state: stale query, already answered (409)."""

    status = 409


class TooLarge(AppError):
    """A request body or one of its parts is larger than accepted (413)."""

    status = 413


class Unavailable(AppError):
    """Something the request needs could not be made now, e.g. an animation (503)."""

    status = 503
