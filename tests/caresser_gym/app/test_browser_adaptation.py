"""Exercise adaptation in a real browser (headless Chromium, Selenium): the therapist sees the
exercise proposed for the next robot session and why, accepts it, and the session is played
with it, logged with it and learnt from.

The run is made by ``caresser run --adapt-exercise`` on a patient who outgrows their exercise
(two robot sessions; the second saturates the tracker at lev_0 and moves the proposal to 4
digits), then opened in ``caresser app --adapt-exercise`` with the same settings.
"""

from __future__ import annotations

import json

import numpy as np
import pytest
import references
from app_helpers import Server, slow_solution
from browser_helpers import (
    Pages,
    board_numbers,
    browser_marks,
    live,
    patient_moves,
    wait_for_assistance,
)

from caresser_gym.cli import main
from caresser_gym.records.logs import session_log

pytestmark = browser_marks()
BUDGET = ["--epochs", "1", "--runs", "20", "--irl-iterations", "30"]
"""The app's GOAL and MCE-IRL budgets; caresser run's default timeout for both."""


@pytest.fixture(scope="module")
def app(tmp_path_factory):
    patient = references.outgrowing_patient(tmp_path_factory.mktemp("patient") / "p")
    run_dir = tmp_path_factory.mktemp("browser") / "run"
    flags = [*BUDGET, "--sessions", "2", "--no-plots", "--quiet", "--adapt-exercise"]
    assert main(["run", "--patient", str(patient), "--out", str(run_dir), *flags]) == 0
    server = Server(run_dir, *BUDGET, "--timeout", "15", "--adapt-exercise")
    holder = {"run_dir": run_dir, "server": server, "pages": Pages(server)}
    yield holder
    holder["pages"].quit()
    server.kill()  # its clean stop is test_server's to check


def test_the_therapist_accepts_the_proposed_exercise_and_the_session_plays_it(app):
    from selenium.webdriver.common.by import By
    from selenium.webdriver.support.ui import Select

    run_dir, pages, server = app["run_dir"], app["pages"], app["server"]
    proposal = json.loads((run_dir / "session_08_to_policy_03" / "learned.json").read_text())[
        "adaptation"
    ]
    proposed = proposal["proposed"]
    assert proposal["changed"] and proposal["saturation"]["state"] == "too_easy"
    # The therapist's page: the proposal, why, the candidates' predictions, the choice set to it.
    driver = pages.therapist()
    pages.until(
        lambda d: d.find_element(By.ID, "exercise-choice").is_displayed(), "no exercise choice"
    )
    shown = driver.find_element(By.ID, "exercise-proposal").text
    assert "Sort the odd numbers in descending order, 4-digit tokens" in shown
    assert "a change" in shown and "3-digit tokens" in shown
    why = driver.find_element(By.ID, "exercise-why").text
    assert "too easy" in why and "lev_0" in why and "predicted" in why
    rows = driver.find_elements(By.CSS_SELECTOR, "#exercise-candidates tbody tr")
    assert len(rows) == len(proposal["candidates"]) >= 2
    table = driver.find_element(By.ID, "exercise-candidates")  # shown with the details
    assert f"{proposal['target']:.2f}" in table.get_attribute("textContent")
    assert (
        Select(driver.find_element(By.ID, "exercise-rule")).first_selected_option.get_attribute(
            "value"
        )
        == proposed["rule"]
    )
    digits = Select(driver.find_element(By.ID, "exercise-digits"))
    assert digits.first_selected_option.get_attribute("value") == str(proposed["digits"])
    # Accept: start the robot session with the choice as proposed.
    pages.click("#start-robot")
    pages.until(lambda d: live(app) is not None, "the robot session did not start")
    assert live(app)["board"]["rule"] == proposed["rule"]
    numbers = board_numbers(app)
    assert all(1000 <= n <= 1999 for n in numbers)  # 4-digit tokens
    # The patient's page says the exercise played.
    pages.patient()
    pages.until(
        lambda d: "odd numbers in descending order" in d.find_element(By.ID, "rule").text,
        "the patient's page does not show the rule",
    )
    # The patient places the five tokens of the proposed exercise, correctly.
    for placed, number in enumerate(slow_solution(numbers, proposed["rule"])):
        step = live(app)["step"]
        wait_for_assistance(app, step)  # the page shows this move's board and help first
        patient_moves(app, number, step)
        assert live(app)["board"]["tokens_placed"] == placed + 1, live(app)["moves"]
    assert live(app)["phase"] == "done"
    # Close the report sheet: the robot learns from the session played with the new exercise.
    pages.therapist()
    pages.click("#close-session")
    pages.until(lambda d: d.find_element(By.ID, "close-confirm").is_displayed(), "no confirmation")
    pages.click("#close-yes")
    state = server.wait_job()
    assert state["job"]["status"] == "done", state["job"]
    step = run_dir / "session_09_to_policy_04"
    played = json.loads((step / "played.json").read_text())
    assert played["exercise"] == proposed and played["source"] == "app"
    log = session_log(step / "log.csv")
    assert log.exercise == (proposed["rule"], proposed["digits"])
    assert np.all(log.table["outcome"].str.startswith("correct"))
    learned = json.loads((step / "learned.json").read_text())
    assert learned["adaptation"]["current"] == proposed
