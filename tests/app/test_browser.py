"""End to end in a real headless browser (Debian's chromium driven by Playwright): start a
session, drive a Driver demonstration with the arrow keys, answer questions by clicking and
by keyboard, reload mid-session, finish and see the result. Screenshots go to
``test-artifacts/``."""

import os
import re
import time

import numpy as np
import pytest

from dempref.core.strategies import STRATEGY_NAMES
from dempref.domains import domain_class

CHROMIUM = "/usr/bin/chromium"
if not os.path.exists(CHROMIUM):
    pytest.skip(f"{CHROMIUM} is missing (apt-get install chromium)", allow_module_level=True)
pytest.importorskip("uvicorn")
sync_api = pytest.importorskip("playwright.sync_api")
expect = sync_api.expect

ARGS = [
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-background-networking",
    "--disable-component-update",
]


class _TestBrowser:
    """The browser, whose pages let the tests' own scripts (``wait_for_function`` evaluates
    strings) run under the app's Content-Security-Policy; ``test_browser_csp.py`` checks
    the app itself under the policy."""

    def __init__(self, browser):
        self._browser = browser

    def new_page(self, **kwargs):
        return self._browser.new_page(bypass_csp=True, **kwargs)

    def __getattr__(self, name):
        return getattr(self._browser, name)


@pytest.fixture
def browser():
    with sync_api.sync_playwright() as playwright:
        browser = playwright.chromium.launch(executable_path=CHROMIUM, args=ARGS)
        yield _TestBrowser(browser)
        browser.close()


@pytest.fixture
def shot(artifacts):
    def save(page, name):
        page.screenshot(path=str(artifacts / f"{name}.png"), full_page=True)

    return save


def question_number(page):
    return int(page.get_attribute("[data-testid=question-title]", "data-number") or 0)


def wait_question(page, number):
    page.wait_for_selector(f"[data-testid=question-title][data-number='{number}']")
    # Both players loaded (canvas sized to the animation).
    page.wait_for_function(
        "Array.from(document.querySelectorAll('.option-canvas')).every(c => c.width === 280)"
    )


def demonstration_page(browser, server_factory, domain):
    """A served app and a page on the demonstration step of a new ``domain`` session;
    also the list that collects the page's script errors."""
    server = server_factory().start()
    page = browser.new_page(viewport={"width": 1100, "height": 900})
    errors = []
    page.on("pageerror", lambda error: errors.append(str(error)))
    page.goto(server.url + "/")
    page.wait_for_selector("[data-testid=start]")
    page.select_option("select[name=domain]", domain)
    page.click("[data-testid=start]")
    return server, page, errors


def wait_kept(page, n):
    """Wait until the page says ``n`` demonstrations are kept."""
    page.wait_for_function(
        f"document.querySelector('[data-testid=kept]').textContent.includes('kept: {n}')"
    )


def session_export(page, server):
    """The JSON export of the session the page shows."""
    session_id = page.evaluate("location.hash.split('/')[2]")
    return page.request.get(f"{server.url}/api/sessions/{session_id}/export").json()


def test_browser_session_end_to_end(browser, server_factory, shot):
    server = server_factory(extra=["--query-set-size", "2000"]).start()
    page = browser.new_page(viewport={"width": 1100, "height": 950})
    errors = []
    page.on("pageerror", lambda error: errors.append(str(error)))

    # 1. Start.
    page.goto(server.url + "/")
    page.wait_for_selector("[data-testid=start]")
    page.fill("input[name=max_queries]", "4")
    page.fill("input[name=cost]", "0")  # no stopping before the 4th answer
    offered = page.eval_on_selector_all(
        "select[name=acquisition] option", "options => options.map(o => o.value)"
    )
    assert offered == list(STRATEGY_NAMES)  # the page offers every strategy of the library
    assert page.input_value("select[name=acquisition]") == "information"
    assert page.input_value("select[name=query_type]") == "weak"
    shot(page, "1-start")
    page.click("[data-testid=start]")

    # 2. A demonstration by keyboard teleoperation, in real time (5 s).
    page.wait_for_selector("[data-testid=drive-canvas]")
    page.keyboard.down("ArrowUp")  # starts the drive and accelerates
    time.sleep(1.2)
    page.keyboard.down("ArrowLeft")
    time.sleep(0.4)
    page.keyboard.up("ArrowLeft")
    time.sleep(0.6)
    page.keyboard.down("ArrowRight")
    time.sleep(0.4)
    page.keyboard.up("ArrowRight")
    shot(page, "2-driving")
    page.keyboard.up("ArrowUp")
    page.wait_for_selector("[data-testid=drive-keep]:not([disabled])", timeout=15_000)
    page.click("[data-testid=drive-replay]")
    time.sleep(1.0)
    page.click("[data-testid=drive-keep]")
    wait_kept(page, 1)
    shot(page, "3-demonstration-kept")
    session_id = page.evaluate("location.hash.split('/')[2]")
    state = page.request.get(f"{server.url}/api/sessions/{session_id}").json()
    assert state["n_demonstrations"] == 1
    page.click("[data-testid=to-questions]")

    # 3. Questions: two clicks, a reload, a click, a keyboard shortcut.
    wait_question(page, 1)
    assert page.inner_text("[data-testid=explanation]").strip()
    assert "Question 1 of at most 4" in page.inner_text("[data-testid=progress]")
    shot(page, "4-question")
    page.click("[data-testid=answer-a]")
    wait_question(page, 2)
    page.click("[data-testid=answer-equal]")
    wait_question(page, 3)
    before = page.get_attribute("#app", "data-query-id")
    page.reload()
    wait_question(page, 3)
    assert page.get_attribute("#app", "data-query-id") == before
    shot(page, "5-question-after-reload")
    page.click("[data-testid=answer-b]")
    wait_question(page, 4)
    page.keyboard.press("1")

    # 4. The result.
    page.wait_for_selector("[data-testid=plot]")
    page.wait_for_function("document.querySelector('[data-testid=plot]').naturalWidth > 0")
    time.sleep(1.0)
    shot(page, "6-result")
    assert "4 answers and 1 demonstration;" in page.inner_text("[data-testid=result]")
    export = page.request.get(f"{server.url}/api/sessions/{session_id}/export").json()
    assert [q["answer_label"] for q in export["queries"]] == ["A", "about_equal", "B", "A"]
    assert export["demonstrations"][0]["source"] == "controls"
    assert not errors


def test_browser_driver_matches_the_python_dynamics(browser, server_factory):
    """The browser's replica of Driver (driver.js) gives the states Driver.rollout_controls
    gives, for the robot and for the other car."""
    from dempref.domains import make

    server = server_factory().start()
    page = browser.new_page()
    page.goto(server.url + "/")
    page.wait_for_selector("[data-testid=start]")
    domain = make("driver")
    controls = np.random.default_rng(3).uniform(-1, 1, size=(50, 2))
    trajectory = domain.rollout_controls(controls)
    robot = np.asarray(page.evaluate("(u) => Driver.rollout(u)", controls.tolist()))
    other = np.asarray(page.evaluate("Driver.otherStates()"))
    np.testing.assert_allclose(robot, trajectory.states, atol=1e-12)
    np.testing.assert_allclose(other, trajectory.extra["other_states"], atol=1e-12)


def test_browser_user_study(browser, server_factory, shot):
    """An experimenter defines a study, a participant answers with the survey items and the
    final comparison, the dashboard shows them."""
    server = server_factory().start()
    page = browser.new_page(viewport={"width": 1100, "height": 950})
    errors = []
    page.on("pageerror", lambda error: errors.append(str(error)))
    page.goto(server.url + "/#/study/new")
    page.wait_for_selector("[data-testid=study-domain]")
    robots = page.eval_on_selector_all(
        "[data-testid=study-domain] option", "os => os.map(o => o.value)"
    )
    assert {"driver", "lds", "fetch"} <= set(robots)  # a list, not free text
    page.fill("[data-testid=study-algorithms]", "information:weak, random:strict")
    page.fill("[data-testid=study-questions]", "1")
    page.fill("[data-testid=study-password]", "pass1234")
    page.click("[data-testid=study-create]")
    page.wait_for_selector("[data-testid=join-link]")
    shot(page, "7-study-new")
    page.goto(page.get_attribute("[data-testid=join-link]", "href"))
    page.click("[data-testid=join]")
    for position in (1, 2):
        wait_question(page, position)
        page.click("[data-testid=answer-a]")  # without the survey: refused
        page.wait_for_selector("#error:not([hidden])")
        page.check("input[name=easy][value='5']")
        page.check("input[name=diff][value=yes]")
        if position == 1:
            shot(page, "8-study-question")
        page.click("[data-testid=answer-a]")
    page.wait_for_selector("[data-testid=final-send]", timeout=60_000)
    shot(page, "9-study-final")
    page.check("input[name=final][value='3']")
    page.click("[data-testid=final-send]")
    page.wait_for_selector("text=All done")
    study_id = page.get_attribute("[data-study]", "data-study")
    page.goto(f"{server.url}/#/study/{study_id}/dashboard")
    page.fill("input[type=password]", "wrong-one")
    page.click("[data-testid=dashboard-open]")
    page.wait_for_selector("#error:not([hidden])")
    assert page.inner_text("#error").startswith("That is not the experimenter password")
    page.fill("input[type=password]", "pass1234")
    page.keyboard.press("Enter")
    page.wait_for_selector("[data-testid=participants] td")
    assert page.is_hidden("#error")  # the old error is gone
    assert "1 participant ·" in page.inner_text("#app")
    shot(page, "10-study-dashboard")
    assert "yes" in page.inner_text("[data-testid=participants]")
    assert not errors


def test_browser_lander_teleoperation(browser, server_factory, shot):
    """Lunar Lander flown live with the arrow keys (the server steps Box2D), replayed and kept."""
    server, page, errors = demonstration_page(browser, server_factory, "lunar_lander")
    page.wait_for_selector("[data-testid=teleop-canvas]", timeout=180_000)  # first use: a set
    page.wait_for_selector("[data-testid=teleop-start]:not([disabled])", timeout=30_000)
    started = time.monotonic()
    page.keyboard.down("ArrowUp")  # starts the flight: main engine
    time.sleep(0.8)
    page.keyboard.down("ArrowRight")
    time.sleep(0.4)
    shot(page, "11-lander-flying")
    page.keyboard.up("ArrowRight")
    page.keyboard.up("ArrowUp")
    page.keyboard.down("ArrowLeft")
    time.sleep(0.4)
    page.keyboard.up("ArrowLeft")
    page.wait_for_selector("[data-testid=teleop-keep]:not([disabled])", timeout=15_000)
    elapsed = time.monotonic() - started
    status = page.inner_text("[data-testid=teleop-status]")
    page.click("[data-testid=teleop-replay]")
    time.sleep(0.5)
    page.click("[data-testid=teleop-keep]")
    wait_kept(page, 1)
    shot(page, "12-lander-kept")
    export = session_export(page, server)
    assert export["demonstrations"][0]["source"] == "controls"
    controls = np.asarray(export["demonstrations"][0]["controls"])
    assert controls.shape == (150, 2)
    assert (controls[:, 0] == 1).sum() >= 10  # the main engine fired
    # Real time: 150 steps of 0.02 s take 3 s unless the flight ended earlier.
    assert "ended" in status or elapsed >= 2.5, (status, elapsed)
    assert not errors


def test_browser_fetch_teleoperation(browser, server_factory, shot):
    """The Fetch arm driven live (arrows move x/y, W lifts; the server steps MuJoCo), kept."""
    server, page, errors = demonstration_page(browser, server_factory, "fetch")
    page.wait_for_selector("[data-testid=teleop-canvas]", timeout=180_000)  # first use: a set
    page.wait_for_selector("[data-testid=teleop-start]:not([disabled])", timeout=60_000)
    page.keyboard.down("ArrowRight")  # starts the episode: +x
    time.sleep(0.5)
    page.keyboard.down("w")  # and up
    time.sleep(0.4)
    shot(page, "13-fetch-moving")
    page.keyboard.up("w")
    page.keyboard.up("ArrowRight")
    page.wait_for_selector("[data-testid=teleop-keep]:not([disabled])", timeout=15_000)
    page.click("[data-testid=teleop-keep]")
    wait_kept(page, 1)
    shot(page, "14-fetch-kept")
    export = session_export(page, server)
    demonstration = export["demonstrations"][0]
    assert demonstration["source"] == "controls"
    controls = np.asarray(demonstration["controls"])
    assert controls.shape == (150, 3)
    assert (controls[:, 0] == 1).sum() >= 10 and (controls[:, 2] == 1).sum() >= 5
    assert np.all(controls[:, 1] == 0)  # no y key was pressed
    assert not errors


def test_browser_gallery_pick_is_kept(browser, server_factory, shot):
    """A robot that cannot be driven live (LDS): pick one of the random tries."""
    server, page, errors = demonstration_page(browser, server_factory, "lds")
    page.wait_for_selector("[data-testid=pick]", timeout=60_000)
    assert page.locator("[data-testid=pick]").count() == 6
    page.locator("[data-testid=pick]").nth(2).click()
    wait_kept(page, 1)
    shot(page, "15-gallery-kept")
    assert page.locator("[data-testid=pick]").nth(2).inner_text() == "Kept ✓"
    export = session_export(page, server)
    assert [d["source"] for d in export["demonstrations"]] == ["trajectory"]
    assert not errors


# ----- every robot, through the real threaded server ---------------------------------------------
# What a person sees: each question's two animations drawn and moving, the result's playing.
CANVAS_STATS = """(selector) => Array.from(document.querySelectorAll(selector)).map((c) => {
  const data = c.getContext("2d").getImageData(0, 0, c.width, c.height).data;
  let sum = 0, sum2 = 0, hash = 0;
  for (let i = 0; i < data.length; i += 4) {
    const y = 0.299 * data[i] + 0.587 * data[i + 1] + 0.114 * data[i + 2];
    sum += y; sum2 += y * y;
    hash = (hash * 31 + data[i] + 7 * data[i + 1] + 13 * data[i + 2]) % 1000000007;
  }
  const n = data.length / 4;
  const std = Math.sqrt(Math.max(0, sum2 / n - (sum / n) ** 2));
  return { std, hash, failed: c.dataset.failed === "true", width: c.width };
})"""
ROBOT_QUERIES = "150"  # small sets: a physics robot's first use takes seconds, not a minute


def canvas_stats(page, selector):
    return page.evaluate(CANVAS_STATS, selector)


def assert_drawn_and_moving(page, selector, n):
    """``n`` canvases drawn (luminance standard deviation over 8 of 255: not a blank or grey
    box, nor a failure message) whose pictures change while they play."""
    before = canvas_stats(page, selector)
    assert len(before) == n
    assert all(not s["failed"] and s["std"] > 8 for s in before), before
    deadline = time.monotonic() + 5  # a loaded machine may draw the next frame late
    while True:
        time.sleep(0.35)
        after = canvas_stats(page, selector)
        moved = all(a["hash"] != b["hash"] for a, b in zip(after, before, strict=True))
        if moved or time.monotonic() > deadline:
            break
    assert moved, (before, after)


# The result page shows the best try of the set at once and, for a robot whose choice is
# optimized over its controls, swaps in the optimized one when it is there: pausing the
# player, loading it beside the first (two result canvases), then playing it.
RESULT_SETTLED = """() => window.demprefPlayable && window.demprefPlayable.kind === 'result'
  && document.querySelector('[data-testid=optimizing]').hidden
  && document.querySelectorAll('[data-testid=result-canvas]').length === 1"""


def wait_result_settled(page):
    """Wait until the result shows the robot's final choice: no swap is pending or under
    way, so nothing but the person changes what the player does."""
    page.wait_for_function(RESULT_SETTLED, timeout=120_000)


def wait_playable(page, number):
    page.wait_for_function(
        f"window.demprefPlayable && window.demprefPlayable.number === {number}", timeout=60_000
    )


def shoot_both_widths(page, shot, name):
    """Screenshots at 1280 and 390 px; nothing wider than the screen from 360 px up."""
    shot(page, f"{name}-1280")
    overflow = {}
    for width in (390, 360):
        page.set_viewport_size({"width": width, "height": 844})
        time.sleep(0.3)
        if width == 390:
            shot(page, f"{name}-390")
        overflow[width] = page.evaluate("document.documentElement.scrollWidth - innerWidth")
    page.set_viewport_size({"width": 1280, "height": 900})
    assert max(overflow.values()) <= 0, f"{name}: wider than the screen by {overflow} px"


def demonstrate_driver(page):
    page.wait_for_selector("[data-testid=drive-canvas]")
    page.keyboard.down("ArrowUp")
    time.sleep(0.5)
    page.keyboard.up("ArrowUp")
    page.wait_for_selector("[data-testid=drive-keep]:not([disabled])", timeout=15_000)
    page.click("[data-testid=drive-keep]")


def demonstrate_live(page, key):
    page.wait_for_selector("[data-testid=teleop-start]:not([disabled])", timeout=60_000)
    page.keyboard.down(key)
    time.sleep(0.5)
    page.keyboard.up(key)
    page.wait_for_selector("[data-testid=teleop-keep]:not([disabled])", timeout=15_000)
    page.click("[data-testid=teleop-keep]")


def demonstrate_gallery(page):
    page.wait_for_selector("[data-testid=pick]:not([disabled])", timeout=60_000)
    page.locator("[data-testid=pick]:not([disabled])").first.click()


DEMONSTRATE = {
    "driver": demonstrate_driver,
    "lds": demonstrate_gallery,
    "lunar_lander": lambda page: demonstrate_live(page, "ArrowUp"),
    "tosser": demonstrate_gallery,
    "fetch": lambda page: demonstrate_live(page, "ArrowRight"),
}


@pytest.fixture(scope="module")
def robots_server(module_server):
    return module_server(extra=["--query-set-size", "2000", "--sim-queries", ROBOT_QUERIES])


@pytest.mark.parametrize("reward", ["linear", "gp"])
@pytest.mark.parametrize("robot", list(DEMONSTRATE))
def test_every_robot_from_start_to_result(robot, reward, browser, robots_server, shot):
    """Start (the first use of a physics robot shows its preparation), demonstrate, answer
    three questions whose two animations are drawn and move, and see the result play: the
    belief over the weights (linear reward), or the reward along each feature, in a plot
    and in words (GP reward)."""
    page = browser.new_page(viewport={"width": 1280, "height": 900})
    errors, failures = [], []
    page.on("pageerror", lambda error: errors.append(str(error)))
    page.on("response", lambda r: failures.append(r.url) if r.status >= 500 else None)
    ready = page.request.get(robots_server.url + "/api/domains").json()["ready"][robot]
    page.goto(robots_server.url + "/")
    page.wait_for_selector("[data-testid=start]")
    page.select_option("select[name=domain]", robot)
    page.select_option("select[name=reward]", reward)
    # A reward that takes one cost kind (a GP: constant) fixes the choice.
    assert page.is_disabled("select[name=cost_kind]") == (reward == "gp")
    # The cost field shows the robot's default for the chosen reward.
    costs = page.request.get(robots_server.url + "/api/domains").json()["default_costs_by_reward"]
    assert float(page.input_value("input[name=cost]")) == pytest.approx(costs[reward][robot])
    page.fill("input[name=max_queries]", "3")
    page.fill("input[name=cost]", "0.01")  # a threshold on the meter; no stop within 3
    page.click("[data-testid=start]")
    if robot == "fetch" and not ready:  # first use: the progress bar shows while it builds
        page.wait_for_selector("[data-testid=preparing]:not([hidden])", timeout=30_000)
    page.wait_for_selector("[data-testid=to-questions]", timeout=120_000)
    DEMONSTRATE[robot](page)
    wait_kept(page, 1)
    # The kept try is described against the robot's random tries (a gallery's first try
    # may be a typical one, described as such).
    kept = page.inner_text("[data-testid=kept]")
    assert "Compared with the robot's random tries, it " in kept or "A typical try" in kept
    page.click("[data-testid=to-questions]")

    for number, key in ((1, "1"), (2, "2"), (3, "0")):
        wait_playable(page, number)
        assert_drawn_and_moving(page, ".option-canvas", 2)
        explanation = page.inner_text("[data-testid=explanation]")
        if "similar in " in explanation:  # the features alike are named in words
            listed = explanation.split("similar in ", 1)[1].rstrip(".")
            cls = domain_class(robot)
            assert set(re.split(r", | and ", listed)) <= {
                cls.feature_words(n).label for n in cls.feature_names
            }, explanation
        assert page.locator("[data-testid=threshold]").count() == 1
        if number == 1 and reward == "linear":
            shoot_both_widths(page, shot, f"robot-{robot}-question")
        page.keyboard.press(key)  # A, B, About equal

    wait_result_settled(page)
    page.wait_for_function("document.querySelector('[data-testid=plot]').naturalWidth > 0")
    # The hint's keys work here too: r plays from the start and space, pressed at once
    # (the shortest clips, Fetch's, last 1.5 s), pauses it: a pause that holds, unlike the
    # clip's own end, so the check waits for nothing transient. Space then plays on.
    play = page.locator("[data-testid=play]")
    page.keyboard.press("r")
    page.keyboard.press(" ")
    expect(play).to_have_text("Play")  # had r not played it, space would have
    page.keyboard.press(" ")
    expect(play).to_have_text("Pause")
    assert_drawn_and_moving(page, "[data-testid=result-canvas]", 1)
    shoot_both_widths(page, shot, f"robot-{robot}-{reward}-result")
    assert "3 answers and 1 demonstration;" in page.inner_text("[data-testid=result]")
    export = session_export(page, robots_server)
    names = export["feature_names"]
    plot = page.get_attribute("[data-testid=plot]", "alt")
    # One row in words per feature, named as the domain names it, beside the plot.
    labels = [domain_class(robot).feature_words(n).label for n in names]
    rows = page.locator("[data-testid=learned-feature]")
    assert rows.count() == len(names)
    shown = [rows.nth(i).locator(".learned-name").inner_text() for i in range(len(names))]
    assert [label.lower() for label in shown] == labels
    assert page.locator("[data-testid=sureness]").inner_text().startswith("The robot is ")
    assert page.locator("[data-testid=ask-more]").is_visible()  # it stopped at the limit
    text = page.inner_text("#app")
    raw = [n for n in names if "_" in n or any(c.isdigit() for c in n)]
    assert not [n for n in raw if n in text], raw  # no short name a person would not know
    if reward == "gp":
        assert plot == "the learned reward along each feature"
        assert page.locator("[data-testid=learned-feature] svg.curve").count() == len(names)
    else:
        assert plot == "belief over the reward weights"
        assert page.locator(".belief-dot").count() == len(names)
    assert export["session"]["config"]["reward"] == reward
    assert [q["answer_label"] for q in export["queries"]] == ["A", "B", "about_equal"]
    assert not errors and not failures, (errors, failures)


def test_a_failed_render_is_a_message_and_its_pick_is_not_kept(browser, server_factory, shot):
    """Without working offscreen GL, Tosser's animations fail: the page says why in place
    of each animation, offers no pick, and the server refuses one (409, not 500)."""
    server = server_factory(
        extra=["--sim-queries", ROBOT_QUERIES], env={"MUJOCO_GL": "osmesa"}
    ).start()  # no OSMesa library here: every MuJoCo render fails
    page = browser.new_page(viewport={"width": 1100, "height": 900})
    statuses = []
    page.on("response", lambda r: statuses.append((r.status, r.url)))
    page.goto(server.url + "/")
    page.wait_for_selector("[data-testid=start]")
    page.select_option("select[name=domain]", "tosser")
    page.click("[data-testid=start]")
    page.wait_for_selector("#error:not([hidden])", timeout=60_000)
    assert "could not be shown" in page.inner_text("#error")
    assert page.locator("canvas[data-failed=true]").count() == 6
    assert page.locator("[data-testid=pick]:not([disabled])").count() == 0
    shot(page, "robot-failed-render-gallery")
    gallery = session_export(page, server)["session"]["id"]
    tried = page.request.get(f"{server.url}/api/sessions/{gallery}/gallery?n=6").json()
    pick = page.request.post(
        f"{server.url}/api/sessions/{gallery}/demonstrations",
        data={"trajectory": tried["trajectories"][0]["trajectory"]},
    )
    assert pick.status == 409 and "not kept" in pick.json()["detail"]
    assert session_export(page, server)["demonstrations"] == []
    page.click("[data-testid=to-questions]")
    page.wait_for_selector(".option-canvas[data-failed=true]", timeout=60_000)
    page.wait_for_selector("#error:not([hidden])")
    assert "could not be made" in page.inner_text("#error")
    assert page.locator("[data-testid=answer-a]:not([disabled])").count() == 0
    shot(page, "robot-failed-render-question")
    assert not [s for s in statuses if s[0] == 500]  # no internal error anywhere
    assert any(s[0] == 503 and "/media/" in s[1] for s in statuses)  # the animation's


def test_a_session_opened_in_another_browser_explains_how_to_resume(browser, server_factory):
    server = server_factory().start()
    first = browser.new_context().new_page()
    first.goto(server.url + "/")
    first.wait_for_selector("[data-testid=start]")
    first.click("[data-testid=start]")
    first.wait_for_selector("[data-testid=to-questions]")
    session_id = first.evaluate("location.hash.split('/')[2]")
    other = browser.new_context().new_page()  # another browser: no cookie
    other.goto(f"{server.url}/#/s/{session_id}/result")
    other.wait_for_selector("[data-testid=other-browser]")
    assert "Continue on another device" in other.inner_text("[data-testid=other-browser]")
    first.click("[data-testid=resume] summary")
    link = first.get_attribute("[data-testid=resume-link]", "value")
    assert session_id in link
    other.goto(link)
    other.wait_for_selector("[data-testid=to-questions]")  # its demonstration page, opened
    assert "token" not in other.url.lower() and session_id in other.url
    state = other.request.get(f"{server.url}/api/sessions/{session_id}")
    assert state.status == 200  # the cookie is set in the other browser now


# ----- words, touch, phones ---------------------------------------------------------------------
PHONE = {"viewport": {"width": 390, "height": 844}, "has_touch": True, "is_mobile": True}


def hold(page, selector, seconds):
    """Press an on-screen button for ``seconds`` as a finger would (pointer events)."""
    page.dispatch_event(selector, "pointerdown", {"pointerId": 1, "isPrimary": True})
    time.sleep(seconds)
    page.dispatch_event(selector, "pointerup", {"pointerId": 1, "isPrimary": True})


@pytest.mark.parametrize(
    ("robot", "button", "column", "value"),
    [
        ("driver", "ArrowUp", 1, 1.0),  # ▲ faster: acceleration 1
        ("lunar_lander", "ArrowUp", 0, 1.0),  # ▲ main engine on
        ("fetch", "ArrowRight", 0, 1.0),  # x ▶
    ],
)
def test_touch_controls_drive_each_live_robot(
    robot, button, column, value, browser, robots_server, shot
):
    """On a phone, the on-screen buttons drive the same key state as the keyboard: holding
    one starts the run and its control shows in the kept demonstration."""
    page = browser.new_page(**PHONE)
    errors = []
    page.on("pageerror", lambda error: errors.append(str(error)))
    page.goto(robots_server.url + "/")
    page.wait_for_selector("[data-testid=start]")
    page.select_option("select[name=domain]", robot)
    page.click("[data-testid=start]")
    page.wait_for_selector("[data-testid=touchpad]", timeout=120_000)
    if robot != "driver":
        page.wait_for_selector("[data-testid=teleop-start]:not([disabled])", timeout=60_000)
    key = f"[data-testid=touchpad] [data-key={button}]"
    assert page.locator(key).is_visible()
    shot(page, f"touch-{robot}-390")
    hold(page, key, 0.8)
    keep = "[data-testid=drive-keep]" if robot == "driver" else "[data-testid=teleop-keep]"
    page.wait_for_selector(f"{keep}:not([disabled])", timeout=15_000)
    page.click(keep)
    wait_kept(page, 1)
    controls = np.asarray(session_export(page, robots_server)["demonstrations"][0]["controls"])
    held = controls[:, column] == value
    assert 5 <= held.sum() < len(controls)  # held for a while, then released
    overflow = page.evaluate("document.documentElement.scrollWidth - innerWidth")
    assert overflow <= 0 and not errors


def test_ask_me_more_after_the_robot_stopped(browser, robots_server, shot):
    """The result says how sure the robot is and, after the limit, "Ask me more" reopens the
    session for more questions; the log keeps the request."""
    page = browser.new_page(viewport={"width": 1280, "height": 900})
    page.goto(robots_server.url + "/")
    page.wait_for_selector("[data-testid=start]")
    page.select_option("select[name=domain]", "lds")
    page.fill("input[name=max_queries]", "2")
    page.fill("input[name=cost]", "0")
    page.click("[data-testid=start]")
    page.click("[data-testid=to-questions]")
    for number in (1, 2):
        wait_playable(page, number)
        page.keyboard.press("1")
    page.wait_for_selector("[data-testid=ask-more]")
    assert "2 answers" in page.inner_text("[data-testid=result]")
    sure = page.inner_text("[data-testid=sureness]")
    assert re.match(r"The robot is (very |fairly |somewhat )?(sure|unsure) of what you want", sure)
    shot(page, "ask-more-result")
    page.click("[data-testid=ask-more]")
    for number in (3, 4, 5, 6, 7):
        wait_playable(page, number)
        page.keyboard.press("2")
    page.wait_for_selector("[data-testid=result]")
    assert "7 answers" in page.inner_text("[data-testid=result]")
    assert "you answered the extra questions you asked for" in page.inner_text("#app")
    export = session_export(page, robots_server)
    assert [m["after"] for m in export["asked_more"]] == ["budget"]
    assert len(export["queries"]) == 7


def test_the_start_page_and_the_study_fit_a_phone(browser, robots_server, shot):
    """390 px: every field fits (no sideways scroll), the preparation bar is in view after
    tapping Start, the 1-7 scale stays on one line, and the password says what it needs."""
    page = browser.new_page(**PHONE)
    page.goto(robots_server.url + "/")
    page.wait_for_selector("[data-testid=start]")
    widths = page.eval_on_selector_all("select, input", "els => els.map(e => e.offsetWidth)")
    assert max(widths) <= 390
    assert page.evaluate("document.documentElement.scrollWidth - innerWidth") <= 0
    options = page.eval_on_selector_all("select[name=domain] option", "os => os.map(o => o.text)")
    assert "Lunar Lander" in options and not [o for o in options if "_" in o]
    shot(page, "start-390")

    page.goto(robots_server.url + "/#/study/new")
    page.wait_for_selector("[data-testid=study-password]")
    assert "At least 4 characters" in page.inner_text("[data-testid=password-hint]")
    page.fill("[data-testid=study-password]", "abc")
    page.click("[data-testid=study-create]")
    page.wait_for_selector("#error:not([hidden])")
    assert "at least 4 characters" in page.inner_text("#error")
    assert page.get_attribute("[data-testid=study-password]", "aria-invalid") == "true"
    page.fill("[data-testid=study-password]", "abcd")
    page.click("[data-testid=study-create]")
    page.goto(page.get_attribute("[data-testid=join-link]", "href"))
    page.click("[data-testid=join]")
    page.wait_for_selector(".likert-points")
    tops = page.eval_on_selector_all(".likert-points label", "ls => ls.map(l => l.offsetTop)")
    assert len(tops) == 7 and len(set(tops)) == 1  # one line
    shot(page, "study-question-390")


def test_the_preparation_bar_is_in_view_on_a_phone(browser, server_factory):
    server = server_factory(extra=["--sim-queries", "3000"]).start()  # a build of some seconds
    page = browser.new_page(**PHONE)
    page.goto(server.url + "/")
    page.wait_for_selector("[data-testid=start]")
    page.select_option("select[name=domain]", "tosser")
    page.click("[data-testid=start]")
    page.wait_for_selector("[data-testid=preparing]:not([hidden])", timeout=30_000)
    box = page.locator("[data-testid=preparing]").bounding_box()
    assert box["y"] >= 0 and box["y"] + box["height"] <= 844 + 1


def test_the_result_plot_has_a_placeholder_until_it_arrives(browser, robots_server):
    page = browser.new_page(viewport={"width": 1280, "height": 900})
    held = []  # the plot's request, let through once the placeholder was seen
    page.route("**/result/*.png", held.append)
    page.goto(robots_server.url + "/")
    page.wait_for_selector("[data-testid=start]")
    page.fill("input[name=max_queries]", "1")
    page.click("[data-testid=start]")
    page.click("[data-testid=to-questions]")
    wait_playable(page, 1)
    page.keyboard.press("1")
    page.wait_for_selector("[data-testid=plot-wait]")
    assert page.inner_text("[data-testid=plot-wait]") == "Drawing the plot…"
    deadline = time.monotonic() + 60
    while not held and time.monotonic() < deadline:
        page.wait_for_timeout(50)  # lets Playwright hand over the routed request
    assert held, "the page did not ask for its plot"
    for route in held:
        route.continue_()
    page.wait_for_function("document.querySelector('[data-testid=plot]').naturalWidth > 0")
    # The image is decoded before its load event runs; the placeholder goes in that event.
    page.wait_for_selector("[data-testid=plot-wait]", state="detached", timeout=10_000)
    assert page.locator(".plot-box.loading").count() == 0


@pytest.mark.parametrize("robot", list(DEMONSTRATE))
def test_a_default_session_with_a_demonstration_asks_at_least_three_questions(
    robot, browser, robots_server
):
    """A session with the app's defaults (its cost of a question and its question limit),
    a demonstration, then answers of a person with a fixed reward, until the stopping rule
    or the limit ends it: at least three questions are asked."""
    page = browser.new_page(viewport={"width": 1280, "height": 900})
    errors = []
    page.on("pageerror", lambda error: errors.append(str(error)))
    page.goto(robots_server.url + "/")
    page.wait_for_selector("[data-testid=start]")
    page.select_option("select[name=domain]", robot)
    page.click("[data-testid=start]")  # the default cost and limit, untouched
    page.wait_for_selector("[data-testid=to-questions]", timeout=120_000)
    DEMONSTRATE[robot](page)
    wait_kept(page, 1)
    page.click("[data-testid=to-questions]")
    session_id = page.evaluate("location.hash.split('/')[2]")
    config = session_export(page, robots_server)["session"]["config"]
    names = session_export(page, robots_server)["feature_names"]
    weights = np.random.default_rng(sum(map(ord, robot))).normal(size=len(names))
    weights = dict(zip(names, weights / np.linalg.norm(weights), strict=True))
    asked = 0
    while True:
        page.wait_for_function(
            "window.demprefPlayable && (window.demprefPlayable.kind === 'result'"
            f" || window.demprefPlayable.number === {asked + 1})",
            timeout=120_000,
        )
        if page.evaluate("window.demprefPlayable.kind === 'result'"):
            break
        query = page.request.get(f"{robots_server.url}/api/sessions/{session_id}/query").json()
        rewards = [
            sum(weights[n] * v for n, v in option["features"].items())
            for option in query["options"]
        ]
        page.keyboard.press("1" if rewards[0] >= rewards[1] else "2")  # A or B
        asked += 1
    assert asked >= 3, f"{robot}: the session stopped after {asked} questions"
    assert asked <= config["max_queries"]
    assert not errors, errors
