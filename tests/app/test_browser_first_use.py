"""First use in a real browser: without the simulators of the ``[domains]`` extra, choosing
a physics robot says at once which command installs them."""

import os
import textwrap
import time

import pytest

CHROMIUM = "/usr/bin/chromium"
if not os.path.exists(CHROMIUM):
    pytest.skip(f"{CHROMIUM} is missing (apt-get install chromium)", allow_module_level=True)
pytest.importorskip("uvicorn")
sync_api = pytest.importorskip("playwright.sync_api")

ARGS = [
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-background-networking",
    "--disable-component-update",
]

# Put on the server's PYTHONPATH: the simulators of the [domains] extra cannot be imported
# in that process, as on an install of the [app] extra alone.
WITHOUT_SIMULATORS = textwrap.dedent(
    """
    import importlib.abc
    import sys

    MISSING = {"gymnasium", "gymnasium_robotics", "mujoco", "Box2D"}


    class Missing(importlib.abc.MetaPathFinder):
        def find_spec(self, name, path=None, target=None):
            if name.partition(".")[0] in MISSING:
                raise ModuleNotFoundError(f"No module named {name!r}", name=name)
            return None


    sys.meta_path.insert(0, Missing())
    """
)


@pytest.fixture
def browser():
    with sync_api.sync_playwright() as playwright:
        browser = playwright.chromium.launch(executable_path=CHROMIUM, args=ARGS)
        yield browser
        browser.close()


def test_without_the_domains_extra_each_physics_robot_says_how_to_install_it(
    browser, server_factory, tmp_path, artifacts
):
    site = tmp_path / "without-simulators"
    site.mkdir()
    (site / "sitecustomize.py").write_text(WITHOUT_SIMULATORS)
    path = os.pathsep.join(p for p in (str(site), os.environ.get("PYTHONPATH", "")) if p)
    server = server_factory(env={"PYTHONPATH": path}).start()
    page = browser.new_page(bypass_csp=True, viewport={"width": 1100, "height": 900})
    errors, preparations = [], []
    page.on("pageerror", lambda error: errors.append(str(error)))
    page.on(
        "response",
        lambda r: preparations.append(r.json()) if r.url.endswith("/api/preparations") else None,
    )
    page.goto(server.url + "/")
    page.wait_for_selector("[data-testid=start]")
    for robot in ("lunar_lander", "tosser", "fetch"):
        page.evaluate("document.getElementById('error').hidden = true")
        page.select_option("select[name=domain]", robot)
        preparations.clear()
        started = time.monotonic()
        page.click("[data-testid=start]")
        page.wait_for_selector("#error:not([hidden])", timeout=10_000)
        seconds = time.monotonic() - started
        message = page.inner_text("#error")
        assert 'pip install "dempref[domains]"' in message, message
        # The first answer of the server already says it: the page shows it without polling.
        assert len(preparations) == 1 and preparations[0]["failed"], preparations
        print(f"{robot}: the install message after {seconds:.2f} s")
        if os.getloadavg()[0] < (os.cpu_count() or 1):  # not on an overloaded machine
            assert seconds <= 1.0, f"{robot}: the message took {seconds:.2f} s"
        assert page.is_enabled("[data-testid=start]")  # the person may choose another robot
        page.screenshot(path=str(artifacts / f"first-use-no-extra-{robot}.png"), full_page=True)
    # Driver needs no simulator: it still starts.
    page.evaluate("document.getElementById('error').hidden = true")
    page.select_option("select[name=domain]", "driver")
    page.click("[data-testid=start]")
    page.wait_for_selector("[data-testid=to-questions]", timeout=120_000)
    assert not errors, errors
    log = server.log.read_text()
    assert "Traceback" not in log, log
