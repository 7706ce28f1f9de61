"""Shared test settings."""

import os

from hypothesis import HealthCheck, settings

settings.register_profile(
    "dempref", deadline=None, suppress_health_check=[HealthCheck.too_slow], max_examples=50
)
settings.load_profile("dempref")
os.environ.setdefault("MUJOCO_GL", "egl")
