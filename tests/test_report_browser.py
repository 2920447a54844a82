"""The report in a real browser (issue 31 item 8): headless Chromium, driven by Selenium, opens the
report of a small fit of the bundled cohort; no console errors, every figure loads, and the
answer (the headline) is on the first screen.

Needs Debian's `chromium` and `chromium-driver` (`make test` installs them where it can: root
and apt-get) and the `selenium` of the test extra; skips, saying which is missing, elsewhere.
"""

import shutil

import pytest

from jaxcilia.data import path as bundled

webdriver = pytest.importorskip("selenium.webdriver", reason="selenium is not installed (pip install '.[test]')")

BROWSER = next((p for p in map(shutil.which, ("chromium", "chromium-browser", "google-chrome")) if p), None)
DRIVER = shutil.which("chromedriver")
pytestmark = pytest.mark.skipif(BROWSER is None or DRIVER is None,
                                reason="no headless Chromium: apt-get install chromium chromium-driver "
                                       "(`make test` does it where it runs as root with apt-get)")
WIDTH, HEIGHT = 1280, 800
"""The first screen: a laptop's browser window, CSS pixels."""


@pytest.fixture(scope="module")
def report(tmp_path_factory):
    from jaxcilia.inference import fit
    from jaxcilia.report import save

    result = fit(bundled("synthetic_cohort.csv"), chains=2, warmup=50, samples=50, progress_bar=False)  # converged or not
    return save(result, tmp_path_factory.mktemp("fit") / "out") / "report.html"


@pytest.fixture(scope="module")
def browser():
    from selenium.webdriver.chrome.service import Service

    options = webdriver.ChromeOptions()
    options.binary_location = BROWSER
    for flag in ("--headless=new", "--no-sandbox", "--disable-gpu", "--disable-dev-shm-usage",
                 f"--window-size={WIDTH},{HEIGHT}"):
        options.add_argument(flag)
    options.set_capability("goog:loggingPrefs", {"browser": "ALL"})
    driver = webdriver.Chrome(service=Service(DRIVER), options=options)
    yield driver
    driver.quit()


def test_report_opens_without_errors_with_every_figure_and_the_answer_first(report, browser, tmp_path):
    browser.get(report.as_uri())
    assert browser.title.startswith("jaxcilia report")
    errors = [e for e in browser.get_log("browser") if e["level"] in ("SEVERE", "ERROR")]
    assert errors == []

    images = browser.execute_script(
        "return Array.from(document.images).map(i => [i.alt, i.complete, i.naturalWidth, i.naturalHeight]);")
    assert len(images) >= 4  # the stiffness figure, the contrasts and per group at least one
    assert [i for i in images if not (i[1] and i[2] > 0 and i[3] > 0)] == []

    viewport = browser.execute_script("return [window.innerWidth, window.innerHeight];")
    box = browser.execute_script(
        "const r = document.querySelector('ul.answer').getBoundingClientRect();"
        "return [r.top, r.bottom, r.left, r.right, document.querySelector('ul.answer').innerText];")
    assert 0 <= box[0] < box[1] <= viewport[1] and 0 <= box[2] < box[3] <= viewport[0], (box, viewport)
    assert "taxol" in box[4].lower() and "untreated" in box[4], box[4]  # a sentence per treatment vs the reference
    assert browser.save_screenshot(str(tmp_path / "first_screen.png"))
