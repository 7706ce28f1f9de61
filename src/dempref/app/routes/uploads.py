"""The route that uploads a trajectory set: features and one animation per trajectory."""

from typing import Annotated

from fastapi import APIRouter, File, Form, UploadFile

from dempref.app.routes import Heavy
from dempref.app.sessions import SessionManager


def router(manager: SessionManager, heavy: Heavy) -> APIRouter:
    """The route of uploaded trajectory sets."""
    routes = APIRouter()

    @routes.post("/api/trajectory-sets", status_code=201, tags=["trajectory sets"])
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

    return routes
