"""Uploaded trajectory sets: an ``.npz`` of features with one GIF or video per trajectory."""

from __future__ import annotations

import io
import secrets
from pathlib import PurePath

import numpy as np

from dempref.app import media
from dempref.app.sessions import BadRequest
from dempref.app.store import Store
from dempref.queries import QuerySet

MAX_TRAJECTORIES = 2000
EXTENSIONS = {".gif": "image/gif", ".mp4": "video/mp4", ".webm": "video/webm"}


def store_trajectory_set(
    store: Store, features_npz: bytes, files: list[tuple[str, bytes]], names: str | None
) -> str:
    """Validate and store an uploaded set; returns its id.

    Args:
        store: the database.
        features_npz: an ``.npz`` holding ``features`` ``(N, d)`` (and optionally ``names``).
        files: ``N`` ``(filename, bytes)`` animations, in the order of the features.
        names: optional comma-separated feature names (else the archive's ``names``).

    Raises:
        BadRequest: on any malformed part.
    """
    try:
        with np.load(io.BytesIO(features_npz), allow_pickle=False) as archive:
            if "features" not in archive.files:
                raise BadRequest(
                    f"the .npz must hold an array 'features' (N, d); it holds {archive.files}."
                )
            features = np.asarray(archive["features"])
            stored_names = archive["names"].tolist() if "names" in archive.files else None
    except (OSError, ValueError) as exc:
        if isinstance(exc, BadRequest):
            raise
        raise BadRequest(f"`features` is not a readable .npz archive ({exc}).") from None
    try:
        query_set = QuerySet.from_features(features, names=stored_names)
    except ValueError as exc:
        raise BadRequest(str(exc)) from None
    n = len(query_set.features)
    if n > MAX_TRAJECTORIES:
        raise BadRequest(f"at most {MAX_TRAJECTORIES} trajectories; got {n}.")
    if names:
        listed = [part.strip() for part in names.split(",")]
        if len(listed) != query_set.d:
            raise BadRequest(f"`names` must list d = {query_set.d} names; got {len(listed)}.")
        stored_names = listed
    if len(files) != n:
        raise BadRequest(f"upload one animation per trajectory: {n} expected, got {len(files)}.")
    rows = []
    for idx, (filename, data) in enumerate(files):
        extension = PurePath(filename).suffix.lower()
        if extension not in EXTENSIONS:
            raise BadRequest(
                f"animation {idx} ({filename!r}) must be one of {', '.join(EXTENSIONS)}."
            )
        try:
            frames, fps = media.decode(data, extension)
        except (OSError, ValueError, RuntimeError) as exc:
            raise BadRequest(f"animation {idx} ({filename!r}) cannot be decoded ({exc}).") from None
        if not frames:
            raise BadRequest(f"animation {idx} ({filename!r}) has no frames.")
        kept, kept_fps = media.subsample(frames, (len(frames) - 1) / fps)
        strip, meta = media.strip(kept, kept_fps)
        rows.append((idx, "strip", strip, meta))
        rows.append((idx, "original", data, {"content_type": EXTENSIONS[extension]}))
    set_id = secrets.token_hex(8)
    buffer = io.BytesIO()
    np.save(buffer, query_set.features, allow_pickle=False)
    store.put_trajectory_set(set_id, buffer.getvalue(), stored_names, rows)
    return set_id
