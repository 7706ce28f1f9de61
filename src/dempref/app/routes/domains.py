"""Routes of the page, the domains a session can use and the building of their query sets."""

from pathlib import Path

from fastapi import APIRouter, BackgroundTasks
from fastapi.responses import FileResponse, Response

from dempref.app.config import (
    ACQUISITION_NAMES,
    QUERY_TYPES,
    REWARDS,
    DomainName,
    Strict,
)
from dempref.app.facts import cost_is_tuned, default_cost, domain_facts, offered_domains
from dempref.app.routes import errors
from dempref.app.sessions import SessionManager
from dempref.domains import names
from dempref.rewards import DEFAULT_REWARD

STATIC = Path(__file__).resolve().parents[1] / "static"


class PreparationRequest(Strict):
    """The query set a session would use, to build before the session starts."""

    domain: DomainName = "driver"


def teleoperated_domains() -> list[str]:
    """The registered domains (not the test variants) a person can teleoperate, in the
    order they were registered."""
    offered = set(offered_domains())
    return [
        name
        for name in names(registration_order=True)
        if name in offered and domain_facts(name).teleoperation is not None
    ]


def router(manager: SessionManager, *, default_domain: str) -> APIRouter:
    """The routes of the page and the domains."""
    routes = APIRouter()

    @routes.get("/", include_in_schema=False)
    def index() -> FileResponse:
        return FileResponse(STATIC / "index.html", headers={"Cache-Control": "no-cache"})

    @routes.get("/favicon.ico", include_in_schema=False)
    def favicon() -> Response:
        return Response(status_code=204)

    @routes.get("/api/domains", tags=["domains"])
    def domains(background: BackgroundTasks) -> dict:
        """The domains a session can use, the default first, with each one's default cost
        of a question (``untuned_costs``: the domains that declare none, whose sessions
        start with no cost) and whether its query set is built; and the ways of choosing
        questions, the question types and the reward models a session can use (the
        library's)."""
        background.add_task(manager.warm_up)  # a page shows the robots: a question may follow
        listed = sorted(manager.domains, key=lambda n: (n != default_domain, n))
        ready = {}
        for name in listed:
            found = manager.resources.preparation(manager.check_config({"domain": name}))
            ready[name] = bool(found and found.status()["ready"])
        return {
            "default": default_domain,
            "domains": listed,
            "teleoperation": teleoperated_domains(),
            "titles": {name: domain_facts(name).title or name for name in listed},
            "default_costs": {name: default_cost(name) for name in listed},
            "default_costs_by_reward": {
                reward: {name: default_cost(name, reward) for name in listed} for reward in REWARDS
            },
            "untuned_costs": {
                reward: [name for name in listed if not cost_is_tuned(name, reward)]
                for reward in REWARDS
            },
            "ready": ready,
            "acquisitions": list(ACQUISITION_NAMES),
            "query_types": list(QUERY_TYPES),
            "rewards": list(REWARDS),
            "default_reward": DEFAULT_REWARD,
            # What the form needs to know of each reward: the cost kinds it takes.
            "reward_costs": {name: list(REWARDS[name].costs) for name in REWARDS},
        }

    @routes.post("/api/preparations", status_code=202, tags=["domains"], responses=errors(404, 503))
    def prepare(body: PreparationRequest) -> dict:
        """Start building the query set of a domain (if it is not built or being built);
        its progress: ``ready``, ``fraction``, ``eta_seconds``, and each stage's (``stages``,
        ``full_ready``). Poll with the same call. A build that failed says why (``failed``,
        ``error``: a missing optional dependency names the command that installs it) to
        the next call, and is started again by the one after."""
        manager.warm_up()
        return manager.prepare(body.model_dump()).status(report=True)

    return routes
