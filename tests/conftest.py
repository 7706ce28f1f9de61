"""Shared test settings."""

import os

from hypothesis import HealthCheck, settings

settings.register_profile(
    "dempref", deadline=None, suppress_health_check=[HealthCheck.too_slow], max_examples=50
)
settings.load_profile("dempref")
os.environ.setdefault("MUJOCO_GL", "egl")


_EXIT_STATUS = {"status": 0}


def pytest_sessionfinish(session, exitstatus):
    _EXIT_STATUS["status"] = int(exitstatus)


def pytest_unconfigure(config):
    """A process pool left behind must not hang the run at interpreter exit: after the
    summary, name it and leave with the tests' own status (the leak is a bug to fix, not a
    reason to stall CI)."""
    import sys
    import threading

    left = [t for t in threading.enumerate() if type(t).__name__ == "_ExecutorManagerThread"]
    if not left:
        return
    sys.stderr.write(
        f"\nwarning: {len(left)} process-pool manager thread(s) still running after the "
        "tests (a pool was not shut down); exiting without waiting for them.\n"
    )
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(_EXIT_STATUS["status"])
