"""Headless Chromium driven by Selenium for the session app's browser tests
(tests/caresser_gym/app/test_browser*.py): the skip (or, with $CARESSER_REQUIRE_BROWSER, the
failure) where the browser is missing, and :class:`Pages`, the therapist's and the patient's
windows of one browser."""

from __future__ import annotations

import os
import shutil
import tempfile
import time

import numpy as np
import pytest
from app_helpers import Server

CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")
CHROMEDRIVER = shutil.which("chromedriver")
MISSING = (
    "browser tests need Chromium and its driver (Debian: apt-get install chromium chromium-driver)"
)
if not (CHROMIUM and CHROMEDRIVER) and os.environ.get("CARESSER_REQUIRE_BROWSER"):
    # CI sets it: there, a missing browser is an error, never a silent skip.
    pytest.fail(f"CARESSER_REQUIRE_BROWSER is set, but the {MISSING}", pytrace=False)


def browser_marks() -> list[pytest.MarkDecorator]:
    """A browser test module's ``pytestmark``: skipped without the browser, and slow."""
    return [
        pytest.mark.skipif(not (CHROMIUM and CHROMEDRIVER), reason=MISSING),
        pytest.mark.slow,  # a browser and a server; seconds to a minute each
    ]


FLAGS = (
    "--headless --no-sandbox --disable-gpu --disable-quic --no-first-run "
    "--disable-background-networking --disable-component-update --disable-sync "
    # both pages run at once in two windows: keep the background one's timers at full speed
    "--disable-background-timer-throttling --disable-renderer-backgrounding "
    "--disable-backgrounding-occluded-windows --lang=en-GB "
    # the pages' prefers-reduced-motion style: no CSS animation (a job's progress bar slides
    # forever, a layout each frame) costs CPU while the tests wait; nothing waits for one
    "--force-prefers-reduced-motion"
).split()
WAIT = 60


class Pages:
    """One browser, two windows: the therapist's page and the patient's (tablet) page.

    ``server``: the app whose pages to open now; :meth:`open` opens another's in the same
    windows (a browser costs seconds of CPU to start and stop: one serves a module's apps)."""

    def __init__(self, server: Server | None = None) -> None:
        from selenium import webdriver
        from selenium.webdriver.chrome.service import Service

        self.profile = tempfile.mkdtemp(prefix="caresser-chromium-")
        options = webdriver.ChromeOptions()
        options.binary_location = CHROMIUM
        for flag in [*FLAGS, f"--user-data-dir={self.profile}"]:
            options.add_argument(flag)
        self.driver = webdriver.Chrome(options=options, service=Service(CHROMEDRIVER))
        self.driver.set_window_size(1280, 1800)
        self.therapist_window = self.driver.current_window_handle
        self.driver.switch_to.new_window("window")
        self.driver.set_window_size(1180, 940)  # a 10" tablet in landscape
        self.patient_window = self.driver.current_window_handle
        if server is not None:
            self.open(server)

    def open(self, server: Server) -> Pages:
        """The therapist's and the patient's pages of ``server``, in their windows; each app
        has its own port, so its pages share no storage with another app's."""
        self.therapist().get(server.url)
        self.patient().get(server.url + "patient?feedback_ms=0")
        return self

    def viewport(self, width: int | None = None, height: int | None = None) -> None:
        """The current window's page at exactly width x height CSS pixels (None: as it was)."""
        if width is None:
            self.driver.execute_cdp_cmd("Emulation.clearDeviceMetricsOverride", {})
            return
        self.driver.execute_cdp_cmd(
            "Emulation.setDeviceMetricsOverride",
            {"width": width, "height": height, "deviceScaleFactor": 1, "mobile": False},
        )

    def therapist(self):
        self.driver.switch_to.window(self.therapist_window)
        return self.driver

    def patient(self):
        self.driver.switch_to.window(self.patient_window)
        return self.driver

    def until(self, condition, message: str, timeout: float = WAIT):
        """Wait for ``condition(driver)``; the pages redraw while polling, so an element that
        was replaced under the test is looked up again."""
        from selenium.common.exceptions import (
            NoSuchElementException,
            StaleElementReferenceException,
        )
        from selenium.webdriver.support.ui import WebDriverWait

        wait = WebDriverWait(
            self.driver,
            timeout,
            poll_frequency=0.05,
            ignored_exceptions=(NoSuchElementException, StaleElementReferenceException),
        )
        return wait.until(condition, message)

    def click(self, css: str) -> None:
        from selenium.webdriver.common.by import By

        def clicked(driver) -> bool:
            element = driver.find_element(By.CSS_SELECTOR, css)
            if not (element.is_enabled() and element.is_displayed()):
                return False
            element.click()
            return True

        self.until(clicked, f"{css} is not clickable")

    def press(self, css: str) -> None:
        """Focus the element and press Enter, as a keyboard (or switch) user does."""
        from selenium.webdriver.common.by import By
        from selenium.webdriver.common.keys import Keys

        def pressed(driver) -> bool:
            element = driver.find_element(By.CSS_SELECTOR, css)
            if not element.is_enabled():
                return False
            element.send_keys(Keys.ENTER)
            return True

        self.until(pressed, f"{css} cannot be pressed")

    def quit(self) -> None:
        self.driver.quit()
        shutil.rmtree(self.profile, ignore_errors=True)


# --- a run's two pages: ``app`` holds the "pages" and the "server" -----------------------


def live(app):
    return app["server"].state()["live"]


def board_numbers(app) -> list[int]:
    grid = np.array(live(app)["board"]["grid"])
    return sorted(grid[1:].ravel().tolist())


def wait_for_assistance(app, step: int) -> int:
    """Wait until the patient's page shows the assistance of ``step``; returns its level."""
    pages = app["pages"]
    pages.patient()

    def shown(driver):
        # One script reads the three attributes together: the page may redraw between reads.
        level, shown_step, board_step = driver.execute_script(
            "const u = document.getElementById('utterance'), b = document.getElementById('board');"
            "return [u.dataset.level, u.dataset.step, b.dataset.step];"
        )
        if level and shown_step == board_step == str(step):
            return (int(level),)
        return None

    return pages.until(shown, f"the patient's page never showed the assistance of move {step}")[0]


def patient_moves(app, number: int | None, step: int, *, keyboard: bool = False) -> None:
    """The patient touches token ``number`` then the next free cell (None: waits out the
    timeout); ``keyboard`` presses Enter on them instead of clicking."""
    pages = app["pages"]
    pages.patient()
    if number is not None:
        for css in (f'button.token[data-number="{number}"]', "#slot-next"):
            pages.press(css) if keyboard else pages.click(css)
    deadline = time.monotonic() + WAIT
    while time.monotonic() < deadline:
        now = live(app)
        if now is None or now["step"] > step:
            return
        time.sleep(0.05)
    raise AssertionError(f"move {step} was not recorded")
