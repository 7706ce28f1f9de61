"""Routes of the user-study mode (:mod:`dempref.app.study`): studies, participants, their
questions, answers, final comparisons and media."""

from typing import Annotated

from fastapi import APIRouter, Depends, Request, Response

from dempref.app.routes import Heavy, errors
from dempref.app.routes.media import MEDIA_REPLY, check_key, media_response, player_links
from dempref.app.security import RateLimits, client_address
from dempref.app.sessions import SessionManager
from dempref.app.study import FinalRating, Studies, StudyAnswer, StudyRequest

PARTICIPANT_ERRORS = errors(403, 404, 409, 503)
"""What a participant's routes can answer: the token, the participant, the state of the
study, an animation not made."""


def router(manager: SessionManager, heavy: Heavy, limits: RateLimits) -> APIRouter:
    """The routes of the user-study mode (``limits``: the rate limits per client)."""
    routes = APIRouter()
    studies = Studies(manager, limits)

    def password(request: Request) -> str | None:
        return request.headers.get("x-study-password")

    def client(request: Request) -> str:
        return client_address(request)

    def participant_token(participant_id: str, request: Request) -> str | None:
        header = request.headers.get("authorization", "")
        if header.lower().startswith("bearer "):
            return header[7:].strip()
        return request.cookies.get(f"dempref_p_{participant_id}")

    Password = Annotated[str | None, Depends(password)]
    Client = Annotated[str, Depends(client)]
    Token = Annotated[str | None, Depends(participant_token)]

    @routes.post("/api/studies", status_code=201, tags=["studies"], responses=errors(429))
    def create_study(body: StudyRequest, who: Client) -> dict:
        """Define a study; the password protects its dashboard and export."""
        study_id = studies.create(body, who)
        return {"id": study_id, "join_url": f"/#/study/{study_id}/join"}

    @routes.get("/api/studies/{study_id}", tags=["studies"], responses=errors(403, 404, 429))
    def dashboard(study_id: str, secret: Password, who: Client) -> dict:
        """Participants and their progress (header ``X-Study-Password``)."""
        return studies.dashboard(study_id, secret, who)

    @routes.get("/api/studies/{study_id}/export", tags=["studies"], responses=errors(403, 404, 429))
    def export(study_id: str, secret: Password, who: Client) -> dict:
        """All responses: answers, timings, survey items, final comparisons."""
        return studies.export(study_id, secret, who)

    @routes.post(
        "/api/studies/{study_id}/participants",
        status_code=201,
        tags=["studies"],
        responses=errors(404, 429),
    )
    def join(study_id: str, who: Client, response: Response) -> dict:
        """Join a study (the link participants get); returns the participant's token."""
        participant_id, token, _ = studies.join(study_id, who)
        response.headers["Cache-Control"] = "no-store"
        response.set_cookie(
            f"dempref_p_{participant_id}", token, httponly=True, samesite="strict", path="/"
        )
        return {"id": participant_id, "token": token}

    @routes.get(
        "/api/participants/{participant_id}/query", tags=["studies"], responses=PARTICIPANT_ERRORS
    )
    def next_step(participant_id: str, token: Token) -> dict:
        """The next question (``stage: question``), final comparison, or ``stage: done``."""
        with manager.priority.foreground():
            return studies.next(participant_id, token)

    @routes.post(
        "/api/participants/{participant_id}/answers",
        tags=["studies"],
        responses=PARTICIPANT_ERRORS,
    )
    def answer(participant_id: str, token: Token, body: StudyAnswer) -> dict:
        """Answer the open question with the two survey items."""
        with manager.priority.foreground():
            return studies.answer(participant_id, token, body)

    @routes.post(
        "/api/participants/{participant_id}/final", tags=["studies"], responses=PARTICIPANT_ERRORS
    )
    def final(participant_id: str, token: Token, body: FinalRating) -> dict:
        """The final 7-point comparison of the current pair of algorithms."""
        return studies.final(participant_id, token, body)

    @routes.get(
        "/api/participants/{participant_id}/media/{media_id}",
        tags=["studies"],
        responses=PARTICIPANT_ERRORS,
    )
    async def participant_media(participant_id: str, media_id: str, token: Token) -> dict:
        """Player metadata of an option shown to the participant (by its opaque id)."""
        session_id, key = studies.media_of(participant_id, token, media_id)
        check_key(key)
        meta = await heavy(manager.player, session_id, key)
        return player_links(meta, f"/api/participants/{participant_id}/media/{media_id}")

    @routes.get(
        "/api/participants/{participant_id}/media/{media_id}/{name}",
        tags=["studies"],
        response_class=Response,
        responses={**MEDIA_REPLY, **PARTICIPANT_ERRORS},
    )
    async def participant_media_file(
        participant_id: str, media_id: str, name: str, token: Token
    ) -> Response:
        """A media file of an option shown to the participant (by its opaque id)."""
        session_id, key = studies.media_of(participant_id, token, media_id)
        return await media_response(heavy, manager, session_id, key, name)

    return routes
