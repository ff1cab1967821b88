"""The session app with timing (``caresser app --timing``, docs/design/timing.md): the
therapist chooses the level and the wait; a robot move shows the policy's planned level and
wait and starts with them or with the therapist's wait; the log records the wait; a patient
who picks a token before the moment moved unassisted; Alg. 1 learns from the timed log."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest
from app_helpers import SMALL, post

from caresser_gym.app.rundir import Run
from caresser_gym.app.server import Controller, create_app
from caresser_gym.learning.policy import Policy
from caresser_gym.records.logs import read_log, session_log
from caresser_gym.sim.goal import TimingRule

TIMED = dataclasses.replace(SMALL, goal=dataclasses.replace(SMALL.goal, timing=TimingRule()))
T = TIMED.timeout
SECONDS = {"now": 0.0, "after_fast": T / 3, "after_medium": 2 * T / 3}
"""The moments' waits, written out for the test's timeout."""


def state(client):
    return client.get("/api/state").get_json()


def live(client):
    return state(client)["live"]


def some_token(live_state) -> int:
    grid = np.array(live_state["board"]["grid"])
    return int(next(n for n in grid[1:].ravel() if n))


def move(client, step, reaction_time):
    body = {"step": step, "number": None, "reaction_time": reaction_time, "elapsed_time": 1.0}
    body["number"] = some_token(live(client))
    return post(client, "/api/move", body)["row"]


def play_therapist(client, rng, made, controller):
    """A whole therapist session: random levels and waits, moves before or after the wait."""
    post(client, "/api/session/start", {"kind": "therapist"})
    replayed, _ = controller.run.load_live()  # a server killed before the first move resumes
    assert replayed.setup.timing and replayed.step == 0
    while (now := live(client)) is not None:
        wait = str(rng.choice(list(SECONDS)))
        level = int(rng.integers(0, 7))
        post(client, "/api/level", {"step": now["step"], "level": level, "wait": wait})
        shown = live(client)
        assert shown["wait"] == {
            "moment": wait,
            "index": list(SECONDS).index(wait),
            "seconds": SECONDS[wait],
        }
        reaction = round(float(rng.uniform(0, T - 0.01)), 3)
        row = move(client, now["step"], reaction)
        made.append((level, SECONDS[wait], reaction))
        assert row["wait"] == SECONDS[wait]


@pytest.fixture(scope="module")
def timed(tmp_path_factory, example_answers):
    """A timed run through the API: two therapist sessions, the offline phase, and a robot
    session's first moves."""
    run_dir = tmp_path_factory.mktemp("timed") / "run"
    controller = Controller(Run(run_dir, 0, TIMED), plots=False)
    client = create_app(controller).test_client()
    post(client, "/api/patient", {"questionnaire": example_answers | {"patient": "P-9"}})
    rng = np.random.default_rng(1)
    made: list = []
    for _ in range(2):
        play_therapist(client, rng, made, controller)
    post(client, "/api/offline", {})
    controller.wait()
    assert state(client)["job"]["status"] == "done", state(client)["job"]
    yield {"run_dir": run_dir, "controller": controller, "client": client, "made": made}
    settled(controller)


def settled(controller):
    """Wait for the controller's background warm-up (JAX's compiler), which an interpreter
    exiting under it aborts noisily."""
    with controller._learner:
        pass


def test_the_therapist_s_waits_are_logged_and_an_early_move_saw_no_offer(timed):
    logs = [
        read_log(timed["run_dir"] / "patient" / f"therapist_session_{n}.csv", timeout=T)
        for n in (1, 2)
    ]
    rows = [row for log in logs for row in log.itertuples(index=False)]
    assert [(int(r.assistance[4:]), r.wait) for r in rows] == [
        (level, wait) for level, wait, _ in timed["made"]
    ]
    # A move picked before the moment moved unassisted: the patient network counts it as lev_0.
    for log in logs:
        validated = session_log(log, timeout=T)
        early = log["reaction_time"].to_numpy() < log["wait"].to_numpy()
        assert early.any() and (~early).any()  # the seed plays both
        np.testing.assert_array_equal(validated.received[early], 0)
        np.testing.assert_array_equal(validated.received[~early], validated.tab[~early])
    # The printed report shows each move's wait and whether the help was offered.
    page = timed["client"].get("/report/1").get_data(as_text=True)
    assert '<th scope="col">wait (s)</th>' in page
    early = logs[0]["reaction_time"] < logs[0]["wait"]
    assert page.count("no: moved first") == early.sum()


def test_a_robot_move_shows_the_planned_level_and_wait_and_the_therapist_overrides_the_wait(
    timed,
):
    client, run_dir = timed["client"], timed["run_dir"]
    policy = Policy.load(run_dir / "offline_to_policy_01" / "policy.json")
    assert policy.n_levels == 21  # a level and a moment
    post(client, "/api/session/start", {"kind": "robot"})
    first = live(client)
    # Before the move starts: the patient waits for the therapist, who sees the plan.
    assert first["phase"] == "choose_level" and first["assistance"] is None
    planned = policy.levels[first["state"]]  # the greedy policy's timed action m L + l
    assert first["planned"]["assistance"]["level"] == planned % 7
    assert first["planned"]["wait"]["index"] == planned // 7
    assert first["planned"]["wait"]["seconds"] == SECONDS[first["planned"]["wait"]["moment"]]
    assert [m["seconds"] for m in first["moments"]] == list(SECONDS.values())
    # A move cannot come before the therapist starts it.
    response = client.post(
        "/api/move", json={"step": 0, "number": 1, "reaction_time": 1.0, "elapsed_time": 1.0}
    )
    assert response.status_code == 409
    # He overrides the wait: after the medium bin; the patient picks a token before it.
    post(client, "/api/offer", {"step": 0, "wait": "after_medium"})
    started = live(client)
    assert started["phase"] == "await_move" and started["planned"] is None
    assert started["wait"]["moment"] == "after_medium"
    assert started["assistance"]["level"] == planned % 7  # the level stays the robot's
    assert started["prompt"]["level"] == 0  # the turn, until the offer
    row = move(client, 0, round(SECONDS["after_medium"] - 0.5, 3))
    assert row["wait"] == SECONDS["after_medium"]
    assert live(client)["last"]["offered"] is False  # moved first: the offer was never made
    # The next move with the planned wait (no override); the patient waits past it.
    second = live(client)
    post(client, "/api/offer", {"step": 1})
    wait = second["planned"]["wait"]["seconds"]
    row = move(client, 1, round(wait + 0.25, 3))
    assert row["wait"] == wait and live(client)["last"]["offered"] is True
    # The journal replays with the waits (a server killed now resumes there).
    replayed, _ = timed["controller"].run.load_live()
    assert [r["wait"] for r in replayed.rows] == [SECONDS["after_medium"], wait]
    assert replayed.step == 2


def test_bad_waits_get_one_clear_error_naming_the_field_and_the_value(timed):
    client = timed["client"]
    step = live(client)["step"]
    for wait in ("later", 2, 2.0, ["now"], "Now"):
        response = client.post("/api/offer", json={"step": step, "wait": wait})
        assert response.status_code == 400
        assert response.get_json()["error"] == (
            "wait must be one of 'now' (0 s), 'after_fast' (2 s), 'after_medium' (4 s), "
            f"got {wait!r}"
        )
    assert live(client)["planned"] is not None  # nothing changed
    # In a robot session the policy chooses the level: the therapist starts its move.
    response = client.post("/api/level", json={"step": step, "level": 2, "wait": "now"})
    assert response.status_code == 400 and "the policy chooses" in response.get_json()["error"]


def test_the_finished_timed_session_updates_the_robot_with_its_waits(timed):
    client, run_dir = timed["client"], timed["run_dir"]
    while (now := live(client))["phase"] != "done":
        post(client, "/api/offer", {"step": now["step"], "wait": "after_fast"})
        move(client, now["step"], 0.5 if now["step"] % 2 else SECONDS["after_fast"] + 0.5)
    post(client, "/api/session/close", {})
    timed["controller"].wait()
    assert state(client)["job"]["status"] == "done", state(client)["job"]
    step = run_dir / "session_03_to_policy_02"
    log = read_log(step / "log.csv", timeout=T)
    played = json.loads((step / "played.json").read_text())
    assert sum(played["wait_counts"]) == played["attempts"] == len(log)
    assert played["offers_unused"] == int((log["reaction_time"] < log["wait"]).sum()) >= 1
    assert Policy.load(step / "policy.json").n_levels == 21
    # GOAL's therapist waited as the therapist's two timed sessions show, offline and after.
    for folder in (run_dir / "offline_to_policy_01", step):
        learned = json.loads((folder / "learned.json").read_text())
        assert learned["goal_timing"].startswith("the therapist's logged waits at ")


def test_a_run_without_timing_refuses_a_wait(tmp_path, example_answers):
    controller = Controller(Run(tmp_path / "run", 0, SMALL), plots=False)
    client = create_app(controller).test_client()
    post(client, "/api/patient", {"questionnaire": example_answers | {"patient": "P-1"}})
    post(client, "/api/session/start", {"kind": "therapist"})
    response = client.post("/api/level", json={"step": 0, "level": 1, "wait": "after_fast"})
    assert response.status_code == 400
    assert response.get_json()["error"] == (
        "wait must be 'now': this run offers every level at once (no timing), got 'after_fast'"
    )
    assert live(client)["timing"] is False and live(client)["moments"] == []
    post(client, "/api/level", {"step": 0, "level": 1})  # no wait: at once, as before
    row = move(client, 0, 1.0)
    assert "wait" not in row and live(client)["last"]["offered"] is True
    assert client.post("/api/offer", json={"step": 1}).status_code == 409
    settled(controller)


def test_a_timed_app_refuses_a_level_only_run_and_an_old_journal_reads_untimed(tmp_path):
    from caresser_gym.app.session import Setup

    Run(tmp_path / "run", 0, SMALL)
    with pytest.raises(ValueError, match=r"goal\.timing"):
        Run(tmp_path / "run", 0, TIMED)
    assert Run(tmp_path / "timed", 0, TIMED).timing
    old = {"kind": "therapist", "session": 1, "rule": "sort_ascending", "digits": 2}
    old |= {"tokens": np.arange(10, 25).reshape(3, 5).tolist(), "n_levels": 7}
    old |= {"max_attempts": 4, "timeout": 15.0, "seed": 0}
    assert Setup.from_dict(old).timing is False  # a journal of an earlier version
    assert Setup.from_dict(old | {"timing": True}).n_actions == 21
    with pytest.raises(ValueError, match="session journal is malformed"):
        Setup.from_dict(old | {"timing": "yes"})


def test_the_warm_up_of_a_timed_run_compiles_the_timed_model():
    from caresser_gym.app import core

    # It raised (and only printed, in the background) with the level-only MDP before.
    core.warm_up(core.Questionnaire.load(core.default_patient_dir() / "questionnaire.json"), TIMED)
