"""Priority and cancellation of renders that wait in a queue (the MuJoCo GL thread).

Renderers that serialize their work (all MuJoCo rendering of a process runs on
one GL thread, :mod:`dempref.domains._mujoco`) take the caller's
:class:`RenderTicket` from :func:`current_ticket`: the queue serves
:data:`FOREGROUND` work before :data:`BACKGROUND` work, frame by frame, and
drops a cancelled render before its next frame. A caller that never sets a
ticket renders in the foreground, so the library needs nothing from it::

    ticket = RenderTicket(BACKGROUND)
    with render_ticket(ticket):
        frames = domain.render(trajectory)  # in any thread; ticket.promote() or
                                            # ticket.cancel() from another thread

This module imports no simulator.
"""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager
from contextvars import ContextVar
from dataclasses import dataclass

from dempref.errors import DemprefError

FOREGROUND = 0
"""Priority of a render someone waits for (served first)."""

BACKGROUND = 1
"""Priority of a render done ahead of time (served when no foreground render waits)."""


class RenderCancelled(DemprefError):
    """The render was cancelled through its ticket before it finished."""


@dataclass
class RenderTicket:
    """A render's priority and cancellation flag, read by the queue before every frame.

    Attributes:
        priority: :data:`FOREGROUND` or :data:`BACKGROUND` (smaller is served first).
        cancelled: set by :meth:`cancel`; the render then ends with :class:`RenderCancelled`.
    """

    priority: int = FOREGROUND
    cancelled: bool = False

    def promote(self) -> None:
        """Serve the rest of this render in the foreground (someone now waits for it)."""
        self.priority = FOREGROUND

    def demote(self) -> None:
        """Serve the rest of this render in the background (whoever waits for it can wait
        longer than for the foreground renders)."""
        self.priority = BACKGROUND

    def cancel(self) -> None:
        """Drop this render before its next frame."""
        self.cancelled = True


_TICKET: ContextVar[RenderTicket | None] = ContextVar("dempref_render_ticket", default=None)


@contextmanager
def render_ticket(ticket: RenderTicket) -> Iterator[RenderTicket]:
    """Renders started in this context (this thread or task) use ``ticket``."""
    token = _TICKET.set(ticket)
    try:
        yield ticket
    finally:
        _TICKET.reset(token)


def current_ticket() -> RenderTicket:
    """The ticket of the current context, or a fresh foreground one."""
    return _TICKET.get() or RenderTicket()


__all__ = [
    "BACKGROUND",
    "FOREGROUND",
    "RenderCancelled",
    "RenderTicket",
    "current_ticket",
    "render_ticket",
]
