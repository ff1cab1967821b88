"""The session app in a real browser: headless Chromium driven by Selenium.

One run, played through the two pages as a therapist and a patient would: the questionnaire,
a therapist session, the offline phase, a robot session with ratings, then a robot session
interrupted by kill -9 and resumed. The tests run in file order on that one run. Each log is
compared with the moves made, replayed by the slow, obvious rules of the tests. Then a clinic
(two patients through a therapist session, then a questionnaire from each persona) and a timed
run, each its own server; one browser opens each app's pages in turn.

They skip, saying why, where Chromium or its driver is not on PATH, unless
$CARESSER_REQUIRE_BROWSER is set (as ``.ci/run`` does): then a missing browser fails the run.

Screenshots of the two views go to $CARESSER_APP_SCREENSHOTS (the README's docs/ pictures are
made with ``CARESSER_APP_SCREENSHOTS=docs``), else to a temporary folder.
"""

from __future__ import annotations

import json
import os
import re
import time
import unicodedata
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from app_helpers import SMALL, Server, slow_replay, slow_solution
from browser_helpers import (
    WAIT,
    Pages,
    board_numbers,
    browser_marks,
    live,
    patient_moves,
    wait_for_assistance,
)

from caresser_gym.learning.policy import Policy
from caresser_gym.records.logs import read_log

pytestmark = browser_marks()
RULE = "sort_descending_odd"
LEARNS_CORRECTIONS = ("--therapist-update", "corrections")  # the report sheet teaches


@pytest.fixture(scope="module")
def browser():
    """The module's one browser: each app's fixture opens its pages in it (the tests run in
    file order, one app at a time)."""
    pages = Pages()
    yield pages
    pages.quit()


@pytest.fixture(scope="module")
def app(tmp_path_factory, browser):
    """The run's server (replaceable: the kill -9 test restarts it) and the two pages."""
    run_dir = tmp_path_factory.mktemp("browser") / "run"
    holder = {"run_dir": run_dir, "server": Server(run_dir, *LEARNS_CORRECTIONS)}
    holder["pages"] = browser.open(holder["server"])
    shots = os.environ.get("CARESSER_APP_SCREENSHOTS")
    holder["shots"] = Path(shots) if shots else tmp_path_factory.mktemp("screenshots")
    holder["shots"].mkdir(parents=True, exist_ok=True)
    holder["shots_due"] = True  # the therapist's page, once
    yield holder
    holder["server"].kill()  # its clean stop is test_server's to check


def choose_token(app, rng, placed: int, numbers: list[int]) -> int:
    """A correct token half of the time, else a wrong one still on the board."""
    solution = slow_solution(numbers, RULE)
    on_board = [n for n in numbers if n not in solution[:placed]]
    if rng.random() < 0.5:
        return solution[placed]
    return int(rng.choice([n for n in on_board if n != solution[placed]]))


def check_highlight(app, level: int, numbers: list[int], placed: int) -> None:
    """The gesture of the level on the patient's board points at the correct token."""
    from selenium.webdriver.common.by import By

    pages = app["pages"]
    pages.patient()
    target = slow_solution(numbers, RULE)[placed]

    def read(driver):
        cell = driver.find_element(By.CSS_SELECTOR, f'button.token[data-number="{target}"]')
        marked = {
            name: {
                (c.get_attribute("data-row"), c.get_attribute("data-col"))
                for c in driver.find_elements(By.CSS_SELECTOR, f".cell.{name}")
            }
            for name in ("hl-row", "hl-area", "hl-token", "hl-offer")
        }
        return cell.get_attribute("data-row"), cell.get_attribute("data-col"), marked

    row, col, marked = pages.until(read, "cannot read the board")
    expected = {
        3: ("hl-row", {(row, str(c)) for c in range(5)}),
        5: ("hl-token", {(row, col)}),
        6: ("hl-offer", {(row, col)}),
    }
    if level in expected:
        name, cells = expected[level]
        assert marked[name] == cells
    elif level == 4:
        assert len(marked["hl-area"]) == 4 and (row, col) in marked["hl-area"]
    else:
        assert not any(marked.values())


def logged(log: pd.DataFrame):
    return [
        (t, es, att, lev, outcome.split("_")[0])
        for t, es, att, lev, outcome in log[
            ["token", "exercise_state", "attempt", "assistance", "outcome"]
        ].itertuples(index=False)
    ]


def replayed(numbers, made):
    """The slow replay of the moves made; the speed bin is the client's, so compare the kind."""
    rows = slow_replay(
        numbers,
        RULE,
        [(n, 0.0 if n is not None else SMALL.timeout, lev) for n, lev in made],
        max_attempts=4,
        timeout=SMALL.timeout,
    )
    return [(t, es, att, lev, outcome.split("_")[0]) for t, es, att, lev, outcome in rows]


def check_times(log: pd.DataFrame) -> None:
    """The client's reaction times are in the bins their outcomes say; timeouts take the timeout."""
    for row in log.itertuples(index=False):
        if row.outcome == "timeout":
            assert (row.reaction_time, row.elapsed_time) == (SMALL.timeout, 0.0)
        else:
            speed = row.outcome.split("_")[1]
            third = int(3 * row.reaction_time // SMALL.timeout)
            assert ["fast", "medium", "slow"][min(third, 2)] == speed
            assert 0 < row.reaction_time < SMALL.timeout and 0 < row.elapsed_time < WAIT


# --- the run, step by step ------------------------------------------------------------------------


def test_the_questionnaire_form_creates_the_patient(app, example_answers):
    from selenium.webdriver.common.by import By
    from selenium.webdriver.support.ui import Select

    pages = app["pages"]
    driver = pages.therapist()
    pages.until(
        lambda d: d.find_element(By.ID, "questionnaire-form").is_displayed(),
        "no questionnaire form",
    )
    driver.find_element(By.ID, "q-patient").send_keys("P-042")
    # Readable exercise names, not the rules' code names.
    names = [o.text for o in Select(driver.find_element(By.ID, "q-rule")).options]
    assert "Sort the odd numbers in descending order" in names and RULE not in names
    Select(driver.find_element(By.ID, "q-rule")).select_by_value(RULE)
    first = next(iter(example_answers["correct_at_attempt"]))
    score = example_answers["correct_at_attempt"][first]
    driver.find_element(By.CSS_SELECTOR, f'label[for="correct_at_attempt-{first}-{score}"]').click()
    # Saved half done: each unanswered question says so beside itself, the first in view.
    driver.find_element(By.ID, "q-submit").click()
    missing = driver.find_elements(By.CSS_SELECTOR, "#questionnaire-form .missing")
    questions = sum(len(example_answers[g]) for g in ("correct_at_attempt", "correct_at_state"))
    questions += len(example_answers["correct_after_level"])
    questions += sum(len(levels) for levels in example_answers["offer_level"].values())
    assert len(missing) == questions - 1
    assert all("Please answer this question." in m.text for m in missing)
    assert driver.execute_script(
        "const r = arguments[0].getBoundingClientRect(); return r.top >= 0 && r.bottom <= innerHeight;",
        missing[0],
    )
    assert (
        f"{questions - 1} questions still to answer" in driver.find_element(By.ID, "q-status").text
    )
    assert not driver.find_element(By.ID, "error").is_displayed()  # not at the top, far away
    # The answers so far are kept: a reloaded page has them.
    draft = app["run_dir"] / "patient" / "questionnaire-draft.json"
    pages.until(lambda d: draft.is_file(), "the answers so far were not kept")
    driver.refresh()
    pages.until(
        lambda d: d.find_element(By.ID, "q-patient").get_attribute("value") == "P-042",
        "the reloaded form lost the pseudonym",
    )
    assert driver.find_element(
        By.CSS_SELECTOR, f'input[name="correct_at_attempt.{first}"][value="{score}"]'
    ).is_selected()
    Select(driver.find_element(By.ID, "q-digits")).select_by_value("3")
    for group in ("correct_at_attempt", "correct_at_state", "correct_after_level"):
        for key, score in example_answers[group].items():
            driver.find_element(By.CSS_SELECTOR, f'label[for="{group}-{key}-{score}"]').click()
    for attempt, levels in example_answers["offer_level"].items():
        for level, score in levels.items():
            Select(driver.find_element(By.NAME, f"offer_level.{attempt}.{level}")).select_by_value(
                str(score)
            )
    driver.save_screenshot(str(app["shots"] / "app-questionnaire.png"))
    driver.find_element(By.ID, "q-submit").click()
    pages.until(
        lambda d: d.find_element(By.ID, "patient-summary").is_displayed(),
        "the patient was not created",
    )
    saved = json.loads((app["run_dir"] / "patient" / "questionnaire.json").read_text())
    assert saved == example_answers | {"patient": "P-042"}
    assert not draft.exists()


def test_a_therapist_session_played_through_the_pages_is_logged_move_for_move(app):
    pages = app["pages"]
    pages.therapist()
    pages.click("#start-therapist")
    pages.until(lambda d: live(app) is not None, "the session did not start")
    numbers = board_numbers(app)
    rng = np.random.default_rng(1)
    made, step = [], 0
    while live(app) is not None:
        now = live(app)
        level = [4, 3, 5, 6, 2, 1, 0][step % 7]
        pages.therapist()
        pages.click(f'button.level[data-level="{level}"][data-step="{step}"]')
        shown = wait_for_assistance(app, step)
        assert shown == level
        check_highlight(app, level, numbers, now["board"]["tokens_placed"])
        if step == 3:  # lev_6: the robot offers the token
            check_the_patient_page_fits(app)
        number = (
            None if step == 2 else choose_token(app, rng, now["board"]["tokens_placed"], numbers)
        )
        patient_moves(app, number, step, keyboard=step == 1)  # move 3 waits out the timeout
        made.append((number, level))
        step += 1
    log = read_log(app["run_dir"] / "patient" / "therapist_session_1.csv", timeout=SMALL.timeout)
    assert logged(log) == replayed(numbers, made)
    assert log.loc[2, "outcome"] == "timeout"
    check_times(log)


def check_the_patient_page_fits(app) -> None:
    """A tablet browser with its toolbar (1024 x 690) and a portrait one (768 x 1024): the
    whole page is on screen, no scrolling; the voice switch says its state."""
    from selenium.webdriver.common.by import By

    pages = app["pages"]
    driver = pages.patient()
    for width, height in ((1024, 690), (768, 1024)):
        pages.viewport(width, height)
        size = driver.execute_script(
            "const e = document.documentElement; return [e.scrollWidth, e.scrollHeight];"
        )
        assert size == [width, height], f"the patient page scrolls at {width}x{height}: {size}"
        if width == 1024:
            driver.save_screenshot(str(app["shots"] / "app-patient.png"))
    pages.viewport()
    switch = driver.find_element(By.ID, "speech-toggle")
    assert switch.text == "Voice: off" and switch.get_attribute("aria-checked") == "false"
    switch.click()
    assert switch.text == "Voice: on" and switch.get_attribute("aria-checked") == "true"
    switch.click()
    assert switch.text == "Voice: off"


def test_the_offline_phase_shows_its_progress_and_learns_the_first_policy(app):
    from selenium.webdriver.common.by import By

    pages = app["pages"]
    driver = pages.therapist()
    pages.click("#learn-offline")
    # Irreversible: first a confirmation with the recommended sessions and what comes next.
    pages.until(lambda d: d.find_element(By.ID, "offline-confirm").is_displayed(), "no question")
    summary = driver.find_element(By.ID, "offline-summary").text
    assert "You have led 1 session; 6 are recommended" in summary
    assert "you cannot add sessions you lead" in summary
    pages.click("#offline-no")  # not yet: nothing happens
    assert not driver.find_element(By.ID, "offline-confirm").is_displayed()
    assert app["server"].state()["job"] is None
    pages.click("#learn-offline")
    pages.click("#offline-yes")
    pages.until(lambda d: d.find_element(By.ID, "job").is_displayed(), "no progress shown")
    assert "The robot prepares its first sessions" in driver.find_element(By.ID, "job-text").text
    pages.until(
        lambda d: d.find_element(By.ID, "job").get_attribute("data-status") == "done",
        "the offline phase did not finish",
        timeout=300,
    )
    assert (app["run_dir"] / "offline_to_policy_01" / "policy.json").is_file()
    assert (app["run_dir"] / "offline_to_policy_01" / "learned.json").is_file()


def play_robot_moves(app, rng, numbers, policy, count, ratings, made, corrections=None):
    """Play up to ``count`` moves of the live robot session, rating each action; at the moves
    of ``corrections`` (step -> level), the therapist also picks the level he would have given."""
    from selenium.webdriver.common.by import By
    from selenium.webdriver.support.ui import Select

    pages = app["pages"]
    for _ in range(count):
        now = live(app)
        if now is None or now["phase"] == "done":
            return
        step = now["step"]
        level = wait_for_assistance(app, step)
        tokens, attempt = now["board"]["tokens_placed"], now["attempt"]
        previous = 0 if not made or made[-1][2] == "correct" else 1 if made[-1][2] == "wrong" else 2
        state = (tokens * 4 + attempt - 1) * 3 + previous
        assert level == policy.levels[state], f"move {step}: the page shows lev_{level}"
        check_highlight(app, level, numbers, tokens)
        rating = 1 + step % 5
        driver = pages.therapist()
        pages.until(
            lambda d: d.find_element(By.ID, "rate-current").is_displayed(), "no rating panel"
        )
        pages.click(f'#rate-current button.rate[data-step="{step}"][data-rating="{rating}"]')
        selected = f'#rate-current button.rate[data-step="{step}"][data-rating="{rating}"]'
        pages.until(
            lambda d, css=selected: (
                d.find_element(By.CSS_SELECTOR, css).get_attribute("aria-pressed") == "true"
            ),
            "the rating was not stored",
        )
        ratings[step] = (f"lev_{level}", rating, "")
        if corrections and step in corrections:
            preferred = f"lev_{corrections[step]}"
            pages.until(
                lambda d: d.find_element(By.ID, "preferred-current").is_enabled(),
                "the level you would have given cannot be chosen after a rating",
            )
            Select(driver.find_element(By.ID, "preferred-current")).select_by_value(preferred)
            pages.until(
                lambda d, preferred=preferred: (
                    app["server"].state()["live"]["ratings"][-1]["preferred"] == preferred
                ),
                "the level you would have given was not stored",
            )
            ratings[step] = (f"lev_{level}", rating, preferred)
        if step == 3 and app["shots_due"]:
            app["shots_due"] = False
            pages.viewport(1024, 768)
            driver.execute_script("window.scrollTo(0, 0)")
            driver.save_screenshot(str(app["shots"] / "app-therapist.png"))
            pages.viewport()
        number = choose_token(app, rng, tokens, numbers)
        patient_moves(app, number, step)
        kind = "correct" if number == slow_solution(numbers, RULE)[tokens] else "wrong"
        made.append((number, level, kind))


def start_robot_session(app) -> list[int]:
    """Start the next robot session from the therapist's page; returns the board's numbers."""
    pages = app["pages"]
    pages.therapist()
    pages.click("#start-robot")
    pages.until(lambda d: live(app) is not None, "the robot session did not start")
    return board_numbers(app)


def close_report(app, ratings, corrections) -> None:
    """The finished session's report sheet: the corrections (step -> level) chosen in its
    moves table, then the session closed and confirmed."""
    from selenium.webdriver.common.by import By
    from selenium.webdriver.support.ui import Select

    pages = app["pages"]
    driver = pages.therapist()
    pages.until(lambda d: d.find_element(By.ID, "report").is_displayed(), "no report sheet")
    state = app["server"].state()
    learning = state["job"] and state["job"]["kind"] == "update" and state["job"]["session"]
    assert learning != state["live"]["robot_session"], "it learnt before the sheet was closed"
    for step, level in corrections.items():
        css = f'#moves select.preferred[data-step="{step}"]'
        pages.until(lambda d, css=css: d.find_element(By.CSS_SELECTOR, css).is_enabled(), css)
        Select(driver.find_element(By.CSS_SELECTOR, css)).select_by_value(f"lev_{level}")
        pages.until(
            lambda d, step=step, level=level: any(
                int(r["step"]) == step and r["preferred"] == f"lev_{level}"
                for r in app["server"].state()["live"]["ratings"]
            ),
            f"the correction of move {step} was not stored",
        )
        ratings[step] = (*ratings[step][:2], f"lev_{level}")
    pages.click("#close-session")
    pages.until(lambda d: d.find_element(By.ID, "close-confirm").is_displayed(), "no confirmation")
    assert "cannot be changed afterwards" in driver.find_element(By.ID, "close-summary").text
    pages.click("#close-yes")


def check_learnt(app, folder: Path, numbers, made, ratings) -> None:
    """After the update: the session's log is the moves made, its ratings the ones given."""
    state = app["server"].wait_job()
    assert state["job"]["status"] == "done", state["job"]
    log = read_log(folder / "log.csv", timeout=SMALL.timeout)
    assert logged(log) == replayed(numbers, [(n, lev) for n, lev, _ in made])
    check_times(log)
    stored = pd.read_csv(folder / "ratings.csv", keep_default_na=False)
    assert {
        int(r.step): (r.assistance, int(r.rating), r.preferred) for r in stored.itertuples()
    } == ratings
    # The corrections were learnt from: the update counted them as the therapist's labels.
    labels = json.loads((folder / "played.json").read_text())["corrections"]
    for step, (given, rating, preferred) in ratings.items():
        expected = preferred or (given if rating == 5 else "")
        assert labels[step] == (int(expected.removeprefix("lev_")) if expected else -1)


def test_a_robot_session_shows_the_policy_s_level_at_every_move_and_stores_the_ratings(app):
    run_dir = app["run_dir"]
    policy = Policy.load(run_dir / "offline_to_policy_01" / "policy.json")
    numbers = start_robot_session(app)
    rng = np.random.default_rng(2)
    ratings, made = {}, []
    play_robot_moves(app, rng, numbers, policy, 100, ratings, made, corrections={1: 2})
    close_report(app, ratings, {0: 6})
    folder = run_dir / "session_02_to_policy_02"  # after one therapist session
    check_learnt(app, folder, numbers, made, ratings)
    played = json.loads((folder / "played.json").read_text())
    learned = json.loads((folder / "learned.json").read_text())
    assert played["attempts"] == len(made) and learned["irl_iterations"] > 0
    assert Policy.load(folder / "policy.json").n_levels == 7
    check_the_printed_report(app, 2, made, ratings)


def check_the_printed_report(app, session: int, made, ratings) -> None:
    """The session's report, printed by Chromium to PDF: its moves, levels, ratings,
    corrections and the history plot."""
    import base64
    import io

    from pypdf import PdfReader
    from selenium.webdriver.common.by import By

    pages = app["pages"]
    driver = pages.therapist()
    link = f'#history tr[data-session="{session}"] a.report-link'
    pages.until(lambda d: d.find_element(By.CSS_SELECTOR, link).is_displayed(), "no report link")
    driver.get(driver.find_element(By.CSS_SELECTOR, link).get_attribute("href"))
    pages.until(
        lambda d: d.execute_script(
            "const i = document.getElementById('report-plot'); return i.complete && i.naturalWidth;"
        ),
        "the report's plot did not load",
    )
    pdf = PdfReader(io.BytesIO(base64.b64decode(driver.print_page())))
    text = " ".join(" ".join(page.extract_text().split()) for page in pdf.pages)
    text = unicodedata.normalize("NFKC", text)  # the PDF's ligatures ("ﬀ") as letters
    assert f"Session {session}: the robot chose the help" in text and "Patient P-042" in text
    from caresser_gym.app.assistance import LEVEL_NAMES as names
    from caresser_gym.app.server import RATING_WORDS as words

    for step, (given, rating, preferred) in ratings.items():
        level = int(given.removeprefix("lev_"))
        corrected = "the same"
        if preferred:
            k = int(preferred.removeprefix("lev_"))
            corrected = rf"{names[k]} \({k}\)"
        row = (
            rf"\b{step + 1} \d \d {names[level]} \({level}\) [a-z, ]+? "
            rf"{rating} · {words[rating]} {corrected}"
        )
        assert re.search(row, text), (row, text)
    assert f"{len(ratings)} of {len(made)} actions rated" in text
    assert sum(len(page.images) for page in pdf.pages) == 1  # the history plot
    driver.get(app["server"].url)  # back to the therapist's page


def test_a_killed_server_resumes_the_robot_session_in_the_browser(app):
    from selenium.webdriver.common.by import By

    pages = app["pages"]
    run_dir = app["run_dir"]
    policy = Policy.load(run_dir / "session_02_to_policy_02" / "policy.json")  # the new one
    numbers = start_robot_session(app)
    # The last session's "done" banner is gone with the new session.
    pages.until(lambda d: not d.find_element(By.ID, "job").is_displayed(), "a stale banner")
    rng = np.random.default_rng(3)
    ratings, made = {}, []
    play_robot_moves(app, rng, numbers, policy, 3, ratings, made)
    port = app["server"].port
    app["server"].kill()
    app["server"] = Server(run_dir, *LEARNS_CORRECTIONS, port=port)
    pages.therapist()
    pages.until(
        lambda d: d.find_element(By.ID, "paused").is_displayed(),
        "the page shows no interrupted session",
    )
    pages.patient()
    pages.until(
        lambda d: "break" in d.find_element(By.ID, "utterance").text,
        "the patient's page is not paused",
    )
    pages.therapist()
    pages.click("#resume")
    play_robot_moves(app, rng, numbers, policy, 100, ratings, made)
    close_report(app, ratings, {})
    check_learnt(app, run_dir / "session_03_to_policy_03", numbers, made, ratings)
    pages.therapist()
    pages.until(
        lambda d: len(d.find_elements(By.CSS_SELECTOR, "#history tbody tr")) == 3,
        "the history lacks sessions",
    )
    # The clinical view by default; the research columns and plots behind "Show details".
    research = "expected attempts (simulation)"
    driver = pages.therapist()
    headers = driver.find_elements(By.CSS_SELECTOR, "#history th")
    assert [h.text for h in headers if h.is_displayed()][:3] == [
        "session",
        "who chose the help",
        "attempts",
    ]
    assert research not in [h.text for h in headers if h.is_displayed()]
    assert not driver.find_element(By.ID, "plot-figure").is_displayed()
    pages.click("#show-details")
    assert research in [
        h.text for h in driver.find_elements(By.CSS_SELECTOR, "#history th") if h.is_displayed()
    ]
    pages.until(
        lambda d: int(d.find_element(By.ID, "plot").get_attribute("naturalWidth") or 0) > 0,
        "the run's plots are not shown",
    )
    pages.click("#show-details")  # back to the clinical view for the tests after


# --- a clinic: two patients through the patient list -------------------------------------------


@pytest.fixture(scope="module")
def clinic_app(tmp_path_factory, browser):
    """A clinic's server in a new folder and the two pages: the two patients of the clinic's
    test, then the personas' patients (their own pseudonyms) of the questionnaire's test."""
    folder = tmp_path_factory.mktemp("browser-clinic") / "clinic"
    holder = {"run_dir": folder, "server": Server(folder, clinic=True)}
    holder["pages"] = browser.open(holder["server"])
    yield holder
    holder["server"].kill()  # its clean stop is test_server's to check


def to_patient_list(pages: Pages) -> None:
    """Back to the clinic's patient list, from a patient's page if the last test left one."""
    if not pages.therapist().current_url.endswith("/clinic"):
        pages.click("#all-patients")
    pages.until(lambda d: d.current_url.endswith("/clinic"), "no way back to the list")


def new_patient(pages: Pages, patient: str) -> None:
    """Create a patient from the clinic's list and wait for their questionnaire form."""
    from selenium.webdriver.common.by import By

    pages.until(lambda d: d.find_element(By.ID, "new-id").is_displayed(), "no new-patient form")
    pages.driver.find_element(By.ID, "new-id").send_keys(patient)
    pages.driver.find_element(By.ID, "create").click()
    pages.until(lambda d: d.find_element(By.ID, "questionnaire-form").is_displayed(), "no form")


def test_a_clinic_with_two_patients_each_through_a_therapist_session(clinic_app):
    from selenium.webdriver.common.by import By

    app, pages = clinic_app, clinic_app["pages"]
    driver = pages.therapist()
    pages.until(lambda d: d.current_url.endswith("/clinic"), "no patient list at first")
    for patient in ("P-1", "P-2"):
        new_patient(pages, patient)
        driver.find_element(By.ID, "q-patient").send_keys(f"Patient {patient}")
        pages.click("#q-example")
        pages.click("#q-submit")
        pages.until(lambda d: d.find_element(By.ID, "patient-summary").is_displayed(), "not saved")
        pages.click("#start-therapist")
        pages.until(lambda d: live(app) is not None, "the session did not start")
        numbers, step = board_numbers(app), 0
        while live(app) is not None:
            placed = live(app)["board"]["tokens_placed"]
            pages.therapist()
            pages.click(f'button.level[data-level="5"][data-step="{step}"]')
            assert wait_for_assistance(app, step) == 5
            patient_moves(app, slow_solution(numbers, RULE)[placed], step)
            step += 1
        assert step == 5  # every token right at once
        driver = pages.therapist()
        pages.click("#all-patients")
        pages.until(lambda d: d.current_url.endswith("/clinic"), "no way back to the list")
    pages.until(
        lambda d: len(d.find_elements(By.CSS_SELECTOR, "#patients tr[data-patient]")) == 2,
        "the list lacks a patient",
    )
    rows = [r.text for r in driver.find_elements(By.CSS_SELECTOR, "#patients tr[data-patient]")]
    assert rows[0].startswith("P-1 Patient P-1 1 0") and rows[1].startswith("P-2 (open)")
    for patient in ("P-1", "P-2"):
        log = app["run_dir"] / patient / "patient" / "therapist_session_1.csv"
        assert len(read_log(log, timeout=SMALL.timeout)) == 5
    pages.click('#patients tr[data-patient="P-1"] button.open')
    pages.until(
        lambda d: d.find_element(By.ID, "run-name").text == "Patient Patient P-1",
        "P-1 did not open",
    )


# --- a questionnaire started from a persona ------------------------------------------------------


def test_a_questionnaire_started_from_each_persona_is_edited_and_saved(clinic_app):
    from selenium.webdriver.common.by import By
    from selenium.webdriver.support.ui import Select

    from caresser_gym.personas import list_personas, load_persona

    app, pages = clinic_app, clinic_app["pages"]  # the clinic's test's patients are P-1, P-2
    driver = pages.therapist()
    to_patient_list(pages)
    for i, name in enumerate(list_personas()):
        persona = load_persona(name).to_dict()
        patient = f"persona-{i + 1}"
        new_patient(pages, patient)
        driver.find_element(By.ID, "q-patient").send_keys(f"Pseudonym {i}")
        Select(driver.find_element(By.ID, "q-persona")).select_by_value(name)
        # Every answer is the persona's now, the exercise too, the pseudonym kept.
        for group in ("correct_at_attempt", "correct_at_state", "correct_after_level"):
            for key, score in persona[group].items():
                css = f'input[name="{group}.{key}"][value="{score}"]'
                assert driver.find_element(By.CSS_SELECTOR, css).is_selected(), (name, css)
        for attempt, levels in persona["offer_level"].items():
            for level, score in levels.items():
                select = Select(driver.find_element(By.NAME, f"offer_level.{attempt}.{level}"))
                assert select.first_selected_option.get_attribute("value") == str(score)
        assert (
            Select(driver.find_element(By.ID, "q-rule")).first_selected_option.get_attribute(
                "value"
            )
            == persona["exercise"]["rule"]
        )
        assert driver.find_element(By.ID, "q-patient").get_attribute("value") == f"Pseudonym {i}"
        # The therapist changes one answer.
        old = persona["correct_at_state"]["end"]
        new = (old + 2) % 6
        driver.find_element(By.CSS_SELECTOR, f'label[for="correct_at_state-end-{new}"]').click()
        if i == 0:  # the draft keeps the persona: a reloaded page still shows it
            draft = app["run_dir"] / patient / "patient" / "questionnaire-draft.json"

            def kept(d, draft=draft, new=new) -> bool:
                if not draft.is_file():
                    return False
                data = json.loads(draft.read_text())
                return data.get("correct_at_state", {}).get("end") == new

            pages.until(kept, "the edited answer was not kept in the draft")
            assert json.loads(draft.read_text())["origin"]["persona"] == name
            driver.refresh()
            pages.until(
                lambda d, name=name: (
                    d.find_element(By.ID, "q-persona").get_attribute("value") == name
                ),
                "the reloaded form lost the persona",
            )
        pages.click("#q-submit")
        pages.until(lambda d: d.find_element(By.ID, "patient-summary").is_displayed(), "not saved")
        saved = json.loads(
            (app["run_dir"] / patient / "patient" / "questionnaire.json").read_text()
        )
        expected = persona | {"patient": f"Pseudonym {i}"}
        expected["correct_at_state"] = persona["correct_at_state"] | {"end": new}
        assert saved == expected | {"origin": {"persona": name, "edited": ["correct_at_state.end"]}}
        pages.click("#all-patients")
        pages.until(lambda d: d.current_url.endswith("/clinic"), "no way back to the list")


# --- a timed run: the help offered at its moment (caresser app --timing) ------------------------


@pytest.fixture(scope="module")
def timed_app(tmp_path_factory, example_answers, browser):
    """A timed run (the test's timeout, 6 s: the moments are at 0, 2 and 4 s) with its patient."""
    run_dir = tmp_path_factory.mktemp("browser-timed") / "run"
    server = Server(run_dir, "--timing")
    status, _ = server.request("/api/patient", {"questionnaire": example_answers})
    assert status == 200
    holder = {"run_dir": run_dir, "server": server, "pages": browser.open(server)}
    yield holder
    server.kill()  # its clean stop is test_server's to check


def offer_on_screen(app, step: int) -> str | None:
    """What the patient's page shows at ``step``: "false" (the turn, no help yet), "true" (the
    help), or None (another move or the feedback); read in one script, as the page redraws."""
    offered, shown_step, board_step, highlighted = (
        app["pages"]
        .patient()
        .execute_script(
            "const u = document.getElementById('utterance'), b = document.getElementById('board');"
            "return [u.dataset.offered, u.dataset.step, b.dataset.step,"
            " document.querySelectorAll('.cell.hl-token, .cell.hl-offer').length];"
        )
    )
    if shown_step != str(step) or board_step != str(step) or offered not in ("true", "false"):
        return None
    assert offered == "true" or not highlighted, "a gesture before the help's moment"
    return offered


def test_a_timed_offer_comes_at_its_moment_only_if_the_patient_has_not_moved(timed_app):
    from selenium.webdriver.common.by import By

    app, pages = timed_app, timed_app["pages"]
    driver = pages.therapist()
    pages.click("#start-therapist")
    pages.until(lambda d: live(app) is not None, "the session did not start")
    numbers, solution = board_numbers(app), None
    solution = slow_solution(numbers, RULE)
    journal = app["run_dir"] / "live" / "log.csv"
    # Move 1: the therapist offers lev_5 after the fast bin (2 s); the patient waits for it.
    pages.until(lambda d: d.find_element(By.ID, "choose-wait").is_displayed(), "no wait to choose")
    options = [e.text for e in driver.find_elements(By.CSS_SELECTOR, "#wait-options label")]
    assert options == [
        "Offer now",
        "Offer after 2 s if the patient has not moved by then",
        "Offer after 4 s if the patient has not moved by then",
    ]
    pages.click('#wait-options input[value="after_fast"]')
    pages.click('button.level[data-level="5"][data-step="0"]')
    status = pages.until(
        lambda d: "Until 2 s" in (t := d.find_element(By.ID, "live-status").text) and t,
        "the therapist's page does not show the wait",
    )
    assert "It is your turn, please move a token" in status and "Pointing a token" in status
    first = pages.until(lambda d: offer_on_screen(app, 0), "move 1 never came on screen")
    started = time.monotonic()
    assert first == "false", "the help came before its moment"
    assert driver.find_element(By.ID, "utterance").text == "It is your turn, please move a token"
    pages.until(lambda d: offer_on_screen(app, 0) == "true", "the help never came", timeout=10)
    assert time.monotonic() - started > 1.0  # the moment (2 s) less the page's poll
    check_highlight(app, 5, numbers, 0)
    patient_moves(app, solution[0], 0)
    row = read_log(journal, timeout=SMALL.timeout).iloc[0]
    assert row["wait"] == 2.0 and row["reaction_time"] >= 2.0 and row["assistance"] == "lev_5"
    # Move 2: lev_6 after the medium bin (4 s); the patient moves at once: no help is offered.
    pages.therapist()
    pages.click('#wait-options input[value="after_medium"]')
    pages.click('button.level[data-level="6"][data-step="1"]')
    assert pages.until(lambda d: offer_on_screen(app, 1), "move 2 never came") == "false"
    patient_moves(app, solution[1], 1)
    row = read_log(journal, timeout=SMALL.timeout).iloc[1]
    assert row["wait"] == 4.0 and row["reaction_time"] < 4.0
    assert live(app)["last"]["offered"] is False
    driver = pages.therapist()
    pages.until(lambda d: len(d.find_elements(By.CSS_SELECTOR, "#moves tbody tr")) == 2, "no moves")
    cells = [
        [td.text for td in tr.find_elements(By.TAG_NAME, "td")][-2:]
        for tr in driver.find_elements(By.CSS_SELECTOR, "#moves tbody tr")
    ]
    assert cells == [["2.0", "yes"], ["4.0", "no: moved first"]]


def test_a_timed_robot_move_shows_the_planned_wait_and_starts_with_the_therapist_s(timed_app):
    from selenium.webdriver.common.by import By

    app, pages, server = timed_app, timed_app["pages"], timed_app["server"]
    # The therapist session finished through the API, then the offline phase.
    while (now := live(app)) is not None:
        step = now["step"]
        status, _ = server.request("/api/level", {"step": step, "level": 3, "wait": "now"})
        assert status == 200
        number = slow_solution(board_numbers(app), RULE)[now["board"]["tokens_placed"]]
        body = {"step": step, "number": number, "reaction_time": 1.0, "elapsed_time": 1.0}
        assert server.request("/api/move", body)[0] == 200
    assert server.request("/api/offline", {})[0] == 200
    assert server.wait_job()["job"]["status"] == "done"
    policy = Policy.load(app["run_dir"] / "offline_to_policy_01" / "policy.json")
    driver = pages.therapist()
    pages.click("#start-robot")
    pages.until(lambda d: d.find_element(By.ID, "plan").is_displayed(), "no plan shown")
    now = live(app)
    action = int(policy.levels[now["state"]])
    level, moment = action % 7, action // 7
    wait = ["now", "after 2 s if the patient has not moved by then"]
    wait += ["after 4 s if the patient has not moved by then"]
    name = now["planned"]["assistance"]["name"]
    assert driver.find_element(By.ID, "plan-text").text == (
        f"Move 1: the robot plans {name} (level {level}), offered {wait[moment]}."
    )
    planned = driver.find_element(By.CSS_SELECTOR, '#plan-buttons button[data-planned="true"]')
    assert planned.text == f"Start: offer {wait[moment]} (planned)"
    # The patient waits for the therapist; he overrides the wait: after the medium bin.
    assert pages.patient().find_element(By.ID, "utterance").text == "Please wait for the therapist."
    pages.therapist()
    pages.click('#plan-buttons button[data-wait="after_medium"]')
    assert pages.until(lambda d: offer_on_screen(app, 0), "the move never came") == "false"
    assert live(app)["wait"]["moment"] == "after_medium"
    pages.until(lambda d: offer_on_screen(app, 0) == "true", "the help never came", timeout=10)
    assert wait_for_assistance(app, 0) == level
