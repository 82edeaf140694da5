"""The report in a real browser: headless Chromium driven through selenium.

Debian's ``chromium`` and ``chromium-driver`` (``.ci/run`` installs them). Without them the test
fails, saying how to install them; it is never skipped (its tests are slow: ``pytest -m "not slow"``
leaves them out while developing).
"""

from __future__ import annotations

import io
import shutil
import time
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from lieswarm.cli import main

EXAMPLES = Path(__file__).resolve().parent.parent / "examples"
CHROMIUM = Path("/usr/bin/chromium")
CHROMEDRIVER = Path("/usr/bin/chromedriver")
#: No network, no first-run pages, no background traffic; --enable-unsafe-swiftshader lets the
#: 3-D (WebGL) scenes render in software, without a GPU, where Chromium otherwise warns it will stop.
FLAGS = (
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--enable-unsafe-swiftshader",
    "--window-size=1200,1000",
)
#: The view's bottom margin in pixels, where the slider and play button are (report.py's layout).
SLIDER_MARGIN = 140
#: Seconds to wait for plotly to draw the view (a loaded shared machine is slow).
DRAW_TIMEOUT = 60


def browser(user_data: Path):
    """A headless Chromium with a new empty profile, its console logged; fails if it is missing."""
    missing = [str(path) for path in (CHROMIUM, CHROMEDRIVER) if not path.exists()]
    if missing:
        pytest.fail(
            f"{', '.join(missing)} missing: install Debian's browser and its driver with "
            "`apt-get install chromium chromium-driver` (.ci/run does)"
        )
    from selenium import webdriver  # selenium is a test extra, needed here only
    from selenium.webdriver.chrome.service import Service

    options = webdriver.ChromeOptions()
    options.binary_location = str(CHROMIUM)
    for flag in (*FLAGS, f"--user-data-dir={user_data}"):
        options.add_argument(flag)
    options.set_capability("goog:loggingPrefs", {"browser": "ALL"})
    return webdriver.Chrome(service=Service(str(CHROMEDRIVER)), options=options)


def picture(driver, element) -> np.ndarray:
    """A screenshot of ``element``, scrolled to the top of the window, as an RGB array."""
    driver.execute_script("arguments[0].scrollIntoView();", element)
    time.sleep(0.5)
    return np.asarray(Image.open(io.BytesIO(element.screenshot_as_png)).convert("RGB"), dtype=float)


def errors(driver) -> list[str]:
    return [entry["message"] for entry in driver.get_log("browser") if entry["level"] == "SEVERE"]


def wait_for(condition, what: str) -> None:
    deadline = time.monotonic() + DRAW_TIMEOUT
    while not condition():
        assert time.monotonic() < deadline, f"{what}: not within {DRAW_TIMEOUT} s"
        time.sleep(0.2)


@pytest.mark.slow
@pytest.mark.parametrize("example", ["three_unicycles", "three_pointers_so3"])
def test_the_report_loads_without_errors_and_its_slider_moves_the_agents(example, tmp_path):
    from selenium.webdriver.common.action_chains import ActionChains
    from selenium.webdriver.common.by import By

    folder = tmp_path / "result"
    arguments = ["solve", str(EXAMPLES / f"{example}.toml"), "--method", "direct", "--intervals", "24"]
    assert main([*arguments, "--explore", "0", "--out", str(folder), "--quiet"]) == 0
    assert main(["report", str(folder)]) == 0
    driver = browser(tmp_path / "profile")
    try:
        driver.get((folder / "report.html").as_uri())
        view = driver.find_element(By.ID, "motion")
        wait_for(
            lambda: driver.execute_script(
                "return !!(arguments[0]._fullLayout && arguments[0]._transitionData._frames.length)", view
            ),
            "the view drawn",
        )
        before = picture(driver, view)
        # Not blank: a white page has no spread of pixel values.
        assert before.std() > 10
        assert driver.execute_script("return arguments[0]._fullLayout.sliders[0].active", view) == 0

        rail = view.find_element(By.CSS_SELECTOR, ".slider-rail-rect")
        ActionChains(driver).move_to_element_with_offset(rail, int(rail.size["width"] * 0.2), 0).click().perform()
        wait_for(
            lambda: driver.execute_script("return arguments[0]._fullLayout.sliders[0].active", view) > 0,
            "the slider moved",
        )
        time.sleep(1)
        after = picture(driver, view)
        assert after.shape == before.shape
        changed = np.any(np.abs(after - before) > 30, axis=2)
        # The agents moved: the picture above the slider and its labels (the bottom margin) changed
        # (seen: 4 % of it for the unicycles, 0.6 % for the pointers; a still picture changes none).
        plot = changed[:-SLIDER_MARGIN]
        assert plot.mean() > 0.002, plot.mean()
        assert errors(driver) == []
    finally:
        driver.quit()
    shutil.rmtree(tmp_path / "profile", ignore_errors=True)
