"""The route that uploads a trajectory set: features and one animation per trajectory."""

from typing import Annotated

from fastapi import APIRouter, File, Form, UploadFile

from dempref.app.routes import Heavy, errors
from dempref.app.sessions import SessionManager


def router(manager: SessionManager, heavy: Heavy) -> APIRouter:
    """The route of uploaded trajectory sets."""
    routes = APIRouter()

    @routes.post(
        "/api/trajectory-sets", status_code=201, tags=["trajectory sets"], responses=errors(413)
    )
    async def upload(
        features: Annotated[UploadFile, File(description=".npz with 'features' (N, d)")],
        media: Annotated[
            list[UploadFile], File(min_length=1, description="one GIF or video per trajectory")
        ],
        names: Annotated[str | None, Form(max_length=2000)] = None,
    ) -> dict:
        """Upload a trajectory set: features and one animation per trajectory, in order.

        A session then uses it with ``"domain": "upload:<id>"``.
        """
        from dempref.app.uploads import MAX_ARCHIVE_BYTES, check_archive_size, store_trajectory_set

        # The parts wait in temporary files; a features part larger than any set's is
        # refused before it is read into memory (a zip directory bomb is 52 MiB).
        check_archive_size(features.size or 0)
        archive = await features.read(MAX_ARCHIVE_BYTES + 1)
        check_archive_size(len(archive))
        blobs = [(m.filename or "", await m.read()) for m in media]
        set_id = await heavy(store_trajectory_set, manager.store, archive, blobs, names)
        return {"id": set_id, "domain": f"upload:{set_id}"}

    return routes
