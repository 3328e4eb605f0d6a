"""The leaderboard page in a real headless Chromium (Debian's chromium and chromium-driver)."""

import shutil

import pytest
from leaderboard_fixtures import write_board

from mixed_traffic.leaderboard import build

CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")
DRIVER = shutil.which("chromedriver") or "/usr/bin/chromedriver"
pytestmark = pytest.mark.skipif(
    CHROMIUM is None or shutil.which(DRIVER) is None,
    reason="chromium and chromedriver are not installed (apt-get install chromium chromium-driver; CI does)",
)
ENTRIES = [("careful", 0, 100.0), ("fast", 3, 900.0), ("reckless", 6, 400.0), ("middling", 1, 50.0)]


@pytest.fixture
def browser(tmp_path):
    webdriver = pytest.importorskip("selenium.webdriver")
    options = webdriver.ChromeOptions()
    options.binary_location = CHROMIUM
    for flag in (
        "--headless",
        "--no-sandbox",
        "--disable-gpu",
        "--disable-dev-shm-usage",
        "--no-first-run",
        "--disable-background-networking",
        "--disable-component-update",
        "--disable-sync",
        f"--user-data-dir={tmp_path / 'profile'}",
    ):
        options.add_argument(flag)
    options.set_capability("goog:loggingPrefs", {"browser": "ALL"})
    driver = webdriver.Chrome(options=options, service=webdriver.ChromeService(executable_path=DRIVER))
    yield driver
    driver.quit()


def names_in_order(driver):
    return [row.get_attribute("data-name") for row in driver.find_elements("css selector", "#board tbody tr")]


def test_the_page_loads_shows_every_submission_and_sorts(tmp_path, browser):
    write_board(tmp_path, ENTRIES)
    build(tmp_path)
    browser.get((tmp_path / "index.html").as_uri())
    errors = [entry for entry in browser.get_log("browser") if entry["level"] == "SEVERE"]
    assert errors == []
    assert names_in_order(browser) == ["careful", "middling", "fast", "reckless"]  # the ranking
    assert len(browser.find_elements("css selector", "#plot circle.point")) == len(ENTRIES)
    heading = next(th for th in browser.find_elements("css selector", "#board th") if th.text.startswith("Mean return"))
    heading.click()
    ascending = names_in_order(browser)
    assert ascending == ["middling", "careful", "reckless", "fast"]
    heading.click()
    assert names_in_order(browser) == ascending[::-1]
    assert [entry for entry in browser.get_log("browser") if entry["level"] == "SEVERE"] == []
