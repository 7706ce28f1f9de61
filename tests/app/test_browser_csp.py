"""The app works under its own Content-Security-Policy in a real browser: start page, a
Driver session's question with both players drawn, a study question, no policy violation."""

import os

import pytest

CHROMIUM = "/usr/bin/chromium"
if not os.path.exists(CHROMIUM):
    pytest.skip(f"{CHROMIUM} is missing (apt-get install chromium)", allow_module_level=True)
pytest.importorskip("uvicorn")
sync_api = pytest.importorskip("playwright.sync_api")

ARGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-background-networking",
        "--disable-component-update"]  # fmt: skip


def test_the_app_runs_under_its_csp_without_violations(server_factory):
    import httpx2 as httpx

    server = server_factory().start()
    with sync_api.sync_playwright() as playwright:
        browser = playwright.chromium.launch(executable_path=CHROMIUM, args=ARGS)
        try:
            page = browser.new_page(viewport={"width": 1100, "height": 900})  # CSP enforced
            problems = []
            page.on("pageerror", lambda error: problems.append(str(error)))
            page.on(
                "console",
                lambda m: problems.append(m.text) if "Content Security Policy" in m.text else None,
            )
            response = page.goto(server.url + "/")
            assert "default-src 'self'" in response.headers["content-security-policy"]
            page.wait_for_selector("[data-testid=start]")
            page.click("[data-testid=start]")
            page.wait_for_selector("[data-testid=drive-canvas]")
            page.reload()  # the session resumes under the policy too
            page.click("[data-testid=to-questions]")
            page.wait_for_selector("[data-testid=question-title]", timeout=60_000)
            page.wait_for_selector(".option-canvas[width='280']", timeout=60_000)
            assert page.locator(".option-canvas[width='280']").count() == 2

            study = httpx.post(
                server.url + "/api/studies",
                json={"algorithms": [{"acquisition": "random"}], "password": "pass-word",
                      "questions_per_algorithm": 1},
            ).json()  # fmt: skip
            page.goto(server.url + study["join_url"])
            page.click("[data-testid=join]")  # a POST from the page: same origin, allowed
            page.wait_for_selector("[data-testid=question-title]", timeout=60_000)
            page.wait_for_selector(".option-canvas[width='280']", timeout=60_000)
            assert problems == []
        finally:
            browser.close()
