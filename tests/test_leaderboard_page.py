"""The leaderboard page in a real headless Chromium (Debian's chromium and chromium-driver)."""

import shutil

import pytest
from leaderboard_fixtures import fake_results, write_board

from mixed_traffic.benchmark.leaderboard import Board, Entry, build
from mixed_traffic.benchmark.leaderboard.page import page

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


HOSTILE = [  # (name, link): what a results file could carry if nothing checked it
    ("<img src=x onerror=\"document.title='pwned'\">", "javascript:document.title='pwned'"),
    ("</td></tr><script>document.title='pwned'</script>", "JaVaScRiPt:document.title='pwned'"),
    ("a\" onmouseover=\"document.title='pwned'", "data:text/html,<script>alert(1)</script>"),
    ("[x](javascript:alert(1)) | *y*", "https://example.org/paper?a=1&b=<2>"),
]


def hostile_board() -> Board:
    entries = []
    for i, (name, link) in enumerate(HOSTILE):
        results = fake_results(f"n{i}", i, 100.0 * i)
        results["submission"].update(name=name, link=link)
        entries.append(Entry(name, results, None))
    return Board("v1", tuple(entries), ("<script>document.title='pwned'</script>.json: unreadable",))


def test_text_and_links_from_results_cannot_script_the_page(tmp_path, browser):
    path = tmp_path / "index.html"
    path.write_text(page(hostile_board()))
    browser.get(path.as_uri())
    assert browser.title == "mixed-traffic leaderboard"
    assert browser.find_elements("css selector", "img") == []
    assert len(browser.find_elements("css selector", "script")) == 1  # the page's own sorting script
    assert names_in_order(browser) == [name for name, _ in HOSTILE]  # every name shown as text
    cells = browser.find_elements("css selector", "#board tbody td.name")
    assert [cell.text for cell in cells] == [name for name, _ in HOSTILE]
    links = [a.get_attribute("href") for a in browser.find_elements("css selector", "a")]
    assert links == ["https://example.org/paper?a=1&b=%3C2%3E"]  # the one http(s) link, and only it
    for element in browser.find_elements("css selector", "#board td.name, #board td.name *"):
        assert element.get_attribute("onmouseover") is None
    assert [entry for entry in browser.get_log("browser") if entry["level"] == "SEVERE"] == []
