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


def _mount_small_tmpfs(folder, size_kib):
    import subprocess

    folder.mkdir(parents=True, exist_ok=True)
    done = subprocess.run(
        ["mount", "-t", "tmpfs", "-o", f"size={size_kib}k", "tmpfs", str(folder)],
        capture_output=True,
        check=False,
    )
    return done.returncode == 0


import pytest  # noqa: E402


@pytest.fixture
def small_disk(tmp_path):
    """A folder on its own 64 KiB file system (``hostile.fill_disk`` fills it: a real ENOSPC);
    needs the right to mount (root), else the test is skipped."""
    import subprocess

    folder = tmp_path / "small-disk"
    if not _mount_small_tmpfs(folder, 64):
        pytest.skip("mounting a small tmpfs needs root")
    try:
        yield folder
    finally:
        subprocess.run(["umount", "-l", str(folder)], check=False)
