"""The session app's server (caresser_gym.app.server) through its HTTP API: whole sessions,
Alg. 3 after a robot session, ratings, resumption after kill -9, access control, the lock."""

from __future__ import annotations

import dataclasses
import filecmp
import json
import os
import shutil
import subprocess
import sys
import types
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from app_helpers import SMALL, Server, play, post, slow_replay

from caresser_gym.app import core
from caresser_gym.app.rundir import Run
from caresser_gym.app.server import Controller, create_app
from caresser_gym.learning.policy import Policy
from caresser_gym.records.logs import read_log
from caresser_gym.sim.goal import GoalConfig


def client_for(run_dir, **kw):
    controller = Controller(Run(run_dir, 0, SMALL))
    return controller, create_app(controller, **kw).test_client()


def logged(log: pd.DataFrame):
    return [
        tuple(r)
        for r in log[["token", "exercise_state", "attempt", "assistance", "outcome"]].itertuples(
            index=False
        )
    ]


@pytest.fixture(scope="module")
def played(tmp_path_factory, example_answers):
    """A run through the API: the questionnaire, two therapist sessions, the offline phase,
    one robot session with ratings, and the start of the second robot session."""
    run_dir = tmp_path_factory.mktemp("api") / "run"
    controller, client = client_for(run_dir)
    rng = np.random.default_rng(0)
    post(client, "/api/patient", {"questionnaire": example_answers | {"patient": "P-7"}})
    therapist = [play(client, "therapist", rng) for _ in range(2)]
    post(client, "/api/offline", {})
    controller.wait()
    assert client.get("/api/state").get_json()["job"]["status"] == "done"
    first_policy = Policy.load(run_dir / "offline_to_policy_01" / "policy.json")
    levels: list = []
    post(client, "/api/session/start", {"kind": "robot"})
    post(client, "/api/rate", {"step": 0, "rating": 4, "preferred": None})  # before the first move
    client.post("/api/session/abandon", json={})  # abandoned: a new board, nothing learnt
    robot = play(client, "robot", rng, levels)
    # The report sheet, completed after the last move: a correction, then a plain 5.
    post(client, "/api/rate", {"step": 0, "rating": 2, "preferred": 5})
    post(client, "/api/rate", {"step": 1, "rating": 5, "preferred": None})
    assert controller.job is None  # nothing is learnt before the sheet is closed
    post(client, "/api/session/close", {})
    controller.wait()
    return {
        "run_dir": run_dir,
        "controller": controller,
        "client": client,
        "therapist": therapist,
        "robot": robot,
        "levels": levels,
        "first_policy": first_policy,
    }


def test_therapist_sessions_are_logged_move_for_move_as_the_rules_give(played):
    run_dir = played["run_dir"]
    for n, (made, numbers) in enumerate(played["therapist"], start=1):
        log = read_log(run_dir / "patient" / f"therapist_session_{n}.csv", timeout=SMALL.timeout)
        assert logged(log) == slow_replay(
            numbers, "sort_descending_odd", made, max_attempts=4, timeout=SMALL.timeout
        )
        assert log["session"].tolist() == [n] * len(made)
        moved = [r for (number, r, _) in made if number is not None and r < SMALL.timeout]
        assert sorted(log.loc[log["outcome"] != "timeout", "reaction_time"]) == sorted(moved)


def test_the_page_is_told_each_stage_of_the_update_as_it_starts(played, tmp_path):
    job = played["client"].get("/api/state").get_json()["job"]
    assert (job["kind"], job["status"], job["session"]) == ("update", "done", 1)
    assert [name for name, _ in job["stages"]] == ["networks", "goal", "irl", "save"]
    assert job["stage"] == "save"  # the last stage it reported
    # The stages as the loop reports them: Alg. 3's, then the files, in that order.
    run = played["controller"].run
    target = Run(tmp_path / "again", run.seed, run.config)
    shutil.copytree(run.patient_dir, target.patient_dir)
    stages = []
    core.learn_offline(target.path, run.config, run.seed, stages.append)
    assert stages == ["networks", "goal", "irl", "save"]
    assert filecmp.cmp(
        target.path / "offline_to_policy_01" / "policy.json",
        run.path / "offline_to_policy_01" / "policy.json",
    )  # the same seed and therapist sessions: the same first policy


def test_the_robot_shows_the_policy_s_level_in_every_state(played):
    policy = played["first_policy"]
    assert played["levels"], "the robot session made no move"
    for state, level in played["levels"]:
        assert level == policy.levels[state]


def test_a_robot_session_runs_alg_3_and_the_next_session_plays_the_new_policy(played):
    run_dir, client = played["run_dir"], played["client"]
    made, numbers = played["robot"]
    folder = run_dir / "session_03_to_policy_02"  # after two therapist sessions
    for name in (
        "log.csv",
        "played.json",
        "ratings.csv",
        "patient.bif",
        "therapist.bif",
        "episodes.csv",
        "reward.csv",
        "policy.json",
        "learned.json",
    ):
        assert (folder / name).is_file(), name
    log = read_log(folder / "log.csv", timeout=SMALL.timeout)
    assert logged(log) == slow_replay(
        numbers, "sort_descending_odd", made, max_attempts=4, timeout=SMALL.timeout
    )
    assert log["session"].unique().tolist() == [3]  # after two therapist sessions
    played = json.loads((folder / "played.json").read_text())
    learned = json.loads((folder / "learned.json").read_text())
    assert played["attempts"] == len(made) and learned["irl_iterations"] > 0
    assert played["source"] == "app" and played["rating"] == 3.5  # (2 + 5) / 2
    # The closed report sheet went with it: the correction, and the 5 as the level given.
    sheet = pd.read_csv(folder / "ratings.csv", keep_default_na=False)
    assert sheet[["step", "rating", "preferred"]].values.tolist() == [[0, 2, "lev_5"], [1, 5, ""]]
    assert played["corrections"] == [5, made[1][2]] + [-1] * (len(made) - 2)
    assert not (run_dir / "live").exists()
    assert len(list((run_dir / "abandoned").iterdir())) == 1
    # The next session starts with policy 2 in the first state.
    post(client, "/api/session/start", {"kind": "robot"})
    live = client.get("/api/state").get_json()["live"]
    assert live["robot_session"] == 2 and live["state"] == 0
    assert live["assistance"]["level"] == Policy.load(folder / "policy.json").levels[0]
    journal = json.loads((run_dir / "live" / "session.json").read_text())
    assert journal["policy"] == "session_03_to_policy_02/policy.json"
    post(client, "/api/rate", {"step": 0, "rating": 2, "preferred": 5})
    post(client, "/api/rate", {"step": 0, "rating": 3, "preferred": None})  # changed its mind
    ratings = pd.read_csv(run_dir / "live" / "ratings.csv", keep_default_na=False)
    assert ratings[["session", "step", "assistance", "rating", "preferred"]].values.tolist() == [
        [4, 0, f"lev_{live['assistance']['level']}", 3, ""]
    ]


def test_the_history_and_summary_have_one_row_per_session(played):
    state = played["client"].get("/api/state").get_json()
    history = state["history"]
    assert [(r["phase"], r["session"]) for r in history] == [
        ("therapist", 1),
        ("therapist", 2),
        ("robot", 3),
    ]
    assert history[2]["attempts"] == len(played["robot"][0])
    summary = pd.read_csv(played["run_dir"] / "summary.csv")
    assert summary["session"].tolist() == [1, 2, 3]
    response = played["client"].get("/plots/run.png")
    assert response.status_code == 200 and response.data[:8] == b"\x89PNG\r\n\x1a\n"


def test_a_closed_report_sheet_is_not_changed_or_closed_again(tmp_path, example_answers):
    controller, client = client_for(tmp_path / "run")
    post(client, "/api/patient", {"questionnaire": example_answers})
    assert client.post("/api/session/close", json={}).status_code == 409  # nothing to close
    play(client, "therapist", np.random.default_rng(5))
    post(client, "/api/offline", {})
    controller.wait()
    play(client, "robot", np.random.default_rng(6))
    post(client, "/api/rate", {"step": 0, "rating": 3, "preferred": 1})
    controller.run.close_sheet(controller.live)  # closed; as if the update were running
    late = client.post("/api/rate", json={"step": 0, "rating": 4, "preferred": None})
    assert late.status_code == 400 and "report sheet of this session is closed" in late.text
    again = client.post("/api/session/close", json={})
    assert again.status_code == 409 and "already closed" in again.get_json()["error"]
    abandon = client.post("/api/session/abandon", json={})
    assert abandon.status_code == 409


def test_a_session_s_report_shows_its_moves_levels_ratings_and_corrections(played):
    client, run_dir = played["client"], played["run_dir"]
    page = client.get("/report/3")
    assert page.status_code == 200
    html = page.get_data(as_text=True)
    log = read_log(run_dir / "session_03_to_policy_02" / "log.csv", timeout=SMALL.timeout)
    assert "Session 3: the robot chose the help" in html and "Patient</dt><dd>P-7" in html
    assert html.count("<tr>") == 1 + len(log)  # the header and one row per move
    rows = html.split("<tbody>")[1].split("<tr>")[1:]
    first = log["assistance"][0]
    assert f"({first[4:]})</td>" in rows[0] and "2 · disagree" in rows[0]
    assert "Pointing a token (5)" in rows[0]  # the correction of move 1
    assert "5 · strongly agree" in rows[1] and "the same" in rows[1]
    assert all("–" in row for row in rows[2:])  # not rated
    assert 'src="/plots/run.png"' in html
    therapist = client.get("/report/1").get_data(as_text=True)
    assert "Session 1: you chose the help" in therapist and "your rating" not in therapist
    missing = client.get("/report/9")
    assert missing.status_code == 400
    assert missing.get_json()["error"] == "session must be a completed session [1, 2, 3], got 9"


def test_requests_that_do_not_fit_the_session_are_refused(played):
    client = played["client"]
    live = client.get("/api/state").get_json()["live"]
    stale = client.post(
        "/api/move",
        json={"step": live["step"] + 1, "number": 1, "reaction_time": 1, "elapsed_time": 1},
    )
    assert stale.status_code == 409 and "is not the move being played" in stale.get_json()["error"]
    assert client.post("/api/level", json={"step": live["step"], "level": 2}).status_code == 400
    bad = client.post("/api/rate", json={"step": 0, "rating": 6, "preferred": None})
    assert (
        bad.status_code == 400 and bad.get_json()["error"] == "rating must be an int in 1..5, got 6"
    )
    future = client.post("/api/rate", json={"step": 3, "rating": 5, "preferred": None})
    assert (
        future.status_code == 400
        and "step must be a move of this session" in future.get_json()["error"]
    )
    again = client.post("/api/session/start", json={"kind": "robot"})
    assert again.status_code == 409 and "a session is live" in again.get_json()["error"]
    therapist = client.post("/api/patient", json={"questionnaire": {}})
    assert (
        therapist.status_code == 400 and "already has its patient" in therapist.get_json()["error"]
    )


def test_a_new_run_refuses_what_it_cannot_do_yet(tmp_path, example_answers):
    _, client = client_for(tmp_path / "run")
    response = client.post("/api/session/start", json={"kind": "therapist"})
    assert (
        response.status_code == 400
        and "fill in the questionnaire first" in response.get_json()["error"]
    )
    bad = dict(example_answers, correct_at_state={"beginning": 4, "middle": 7, "end": 1})
    response = client.post("/api/patient", json={"questionnaire": bad})
    assert response.status_code == 400
    assert (
        response.get_json()["error"]
        == "questionnaire: correct_at_state.middle must be a score in 0..5, got 7"
    )
    post(client, "/api/patient", {"questionnaire": example_answers})
    response = client.post("/api/offline", json={})
    assert (
        response.status_code == 400
        and "record at least one therapist session" in response.get_json()["error"]
    )
    response = client.post("/api/session/start", json={"kind": "robot"})
    assert "learn the robot's first policy" in response.get_json()["error"]
    response = client.post("/api/session/start", json={"kind": "nurse"})
    assert response.get_json()["error"] == "kind must be 'therapist' or 'robot', got 'nurse'"


def test_state_changes_must_be_same_origin_json_to_this_machine(tmp_path):
    _, client = client_for(tmp_path / "run")
    form = client.post("/api/session/start", data={"kind": "therapist"})
    assert form.status_code == 415
    cross = client.post(
        "/api/session/start", json={"kind": "therapist"}, headers={"Origin": "http://evil.example"}
    )
    assert cross.status_code == 403 and "cross-origin" in cross.get_json()["error"]
    rebound = client.get("/api/state", headers={"Host": "evil.example:8000"})
    assert rebound.status_code == 403
    page = client.get("/")
    assert (
        page.status_code == 200 and "default-src 'self'" in page.headers["Content-Security-Policy"]
    )


def test_with_an_access_token_every_request_needs_it(tmp_path):
    _, client = client_for(tmp_path / "run", token="s3cret-token")
    assert client.get("/api/state").status_code == 401
    assert client.get("/", headers={"Host": "10.0.0.5:8000"}).status_code == 401
    assert client.get("/api/state", headers={"X-Caresser-Token": "wrong"}).status_code == 401
    assert client.get("/api/state", headers={"X-Caresser-Token": "s3cret-token"}).status_code == 200
    first = client.get("/patient?token=s3cret-token", headers={"Host": "10.0.0.5:8000"})
    assert first.status_code == 302 and first.headers["Location"] == "/patient"
    assert (
        "HttpOnly" in first.headers["Set-Cookie"]
        and "SameSite=Strict" in first.headers["Set-Cookie"]
    )
    assert (
        client.get("/patient", headers={"Host": "10.0.0.5:8000"}).status_code == 200
    )  # the cookie


def test_a_run_directory_that_is_not_an_app_run_is_refused(tmp_path):
    (tmp_path / "thesis").mkdir()
    (tmp_path / "thesis" / "chapter1.tex").write_text("keep")
    with pytest.raises(ValueError, match="is not empty and is not a run directory"):
        Run(tmp_path / "thesis", 0, SMALL)
    Run(tmp_path / "run", 0, SMALL)
    with pytest.raises(ValueError, match=r"was made with other settings \(seed: 0 -> 1\)"):
        Run(tmp_path / "run", 1, SMALL)
    with pytest.raises(ValueError, match=r"other settings \(config.goal.runs: 20 -> 21\)"):
        Run(tmp_path / "run", 0, dataclasses.replace(SMALL, goal=GoalConfig(epochs=1, runs=21)))
    (tmp_path / "file").write_text("")
    with pytest.raises(ValueError, match=r"run directory '.*file' is a file"):
        Run(tmp_path / "file", 0, SMALL)


# --- the real server, in a subprocess -----------------------------------------------------------


def play_moves(server, count, rng):
    """Play ``count`` moves of the live therapist session; returns (number, reaction, level)."""
    made = []
    for _ in range(count):
        live = server.state()["live"]
        if live["phase"] == "choose_level":
            level = int(rng.integers(0, 7))
            assert server.request("/api/level", {"step": live["step"], "level": level})[0] == 200
            live = server.state()["live"]
        grid = np.array(live["board"]["grid"])
        number = int(rng.choice([n for n in grid[1:].ravel() if n]))
        reaction = round(float(rng.uniform(0, SMALL.timeout)), 3)
        body = {
            "step": live["step"],
            "number": number,
            "reaction_time": reaction,
            "elapsed_time": 1.0,
        }
        status, answer = server.request("/api/move", body)
        assert status == 200, answer
        made.append((number, reaction, live["assistance"]["level"]))
        if server.state()["live"] is None:
            break
    return made


def second_app_is_refused(run_dir: Path, holder: Server) -> None:
    """``caresser app`` on ``run_dir``, which ``holder`` serves, exits at once, saying who
    holds it."""
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(sys.path))
    command = [sys.executable, "-m", "caresser_gym.cli", "app", "--run", str(run_dir)]
    result = subprocess.run(
        [*command, "--port", "0"], capture_output=True, text=True, env=env, timeout=60
    )
    assert result.returncode == 1  # as every command exits on a held directory
    assert result.stderr.splitlines()[-1].startswith(
        f"caresser app: error: directory '{run_dir}' is locked by process "
        f"{holder.process.pid} (caresser app) since "
    )


@pytest.mark.slow  # two servers in subprocesses
def test_a_server_killed_with_sigkill_resumes_the_session_where_the_log_stops(
    tmp_path, example_answers
):
    """Also: while the first server runs, a second app on its run directory is refused (the
    lock it holds is the one the killed server leaves stale)."""
    run_dir = tmp_path / "run"
    rng = np.random.default_rng(4)
    server = Server(run_dir)
    try:
        second_app_is_refused(run_dir, server)
        assert server.request("/api/patient", {"questionnaire": example_answers})[0] == 200
        assert server.request("/api/session/start", {"kind": "therapist"})[0] == 200
        numbers = sorted(np.array(server.state()["live"]["board"]["grid"])[1:].ravel().tolist())
        made = play_moves(server, 3, rng)
        live = server.state()["live"]
        assert (
            server.request("/api/level", {"step": live["step"], "level": 6})[0] == 200
        )  # in flight
    finally:
        server.kill()
    assert (run_dir / ".lock").exists()  # left behind by the killed server: stale
    killed = server.process.pid
    server = Server(run_dir, port=0)
    try:
        assert any(
            line.startswith(f"note: took over the lock left by process {killed} (caresser app)")
            and line.endswith(", which is not running")
            for line in server.lines
        ), server.lines
        live = server.state()["live"]
        assert live["paused"] and live["step"] == 3 and live["phase"] == "choose_level"
        status, answer = server.request("/api/level", {"step": 3, "level": 2})
        assert status == 409 and "paused" in answer["error"]
        assert server.request("/api/session/resume", {})[0] == 200
        while server.state()["live"] is not None:
            made += play_moves(server, 1, rng)
        log = read_log(run_dir / "patient" / "therapist_session_1.csv", timeout=SMALL.timeout)
        assert logged(log) == slow_replay(
            numbers, "sort_descending_odd", made, max_attempts=4, timeout=SMALL.timeout
        )
    finally:
        server.stop()
    assert "stopping; the run directory is saved" in server.lines
    assert not (run_dir / ".lock").exists()


def test_bound_to_another_address_the_app_prints_a_token_and_requires_it(tmp_path):
    server = Server(tmp_path / "run", "--host", "0.0.0.0")
    try:
        assert server.token and any("access token:" in line for line in server.lines)
        assert server.request("/api/state")[0] == 401
        assert server.request("/api/state", token="not-it")[0] == 401
        assert server.request("/api/state", token=server.token)[0] == 200
        import http.cookiejar
        import urllib.request

        browser = urllib.request.build_opener(
            urllib.request.HTTPCookieProcessor(http.cookiejar.CookieJar())
        )
        with browser.open(f"{server.url}patient?token={server.token}", timeout=30) as page:
            assert page.status == 200 and page.url == f"{server.url}patient"  # token now a cookie
        with browser.open(f"{server.url}api/state", timeout=30) as state:
            assert state.status == 200
    finally:
        server.stop()


def test_the_patient_data_stays_in_the_run_directory(played):
    run_dir: Path = played["run_dir"]
    written = {p for p in run_dir.rglob("*") if p.is_file()}
    assert all(run_dir in p.parents for p in written)
    assert (run_dir / "patient" / "questionnaire.json").is_file()


# --- bad requests: each a 4xx with a clear message, never a 500 --------------------------------


@pytest.fixture
def therapist_live(tmp_path, example_answers):
    """A run with its patient and a therapist session at its first move, the level chosen."""
    controller, client = client_for(tmp_path / "run")
    post(client, "/api/patient", {"questionnaire": example_answers})
    post(client, "/api/session/start", {"kind": "therapist"})
    post(client, "/api/level", {"step": 0, "level": 4})
    return controller, client


def test_a_body_over_the_size_limit_is_refused_before_it_is_parsed(therapist_live, monkeypatch):
    from caresser_gym.app import server

    _, client = therapist_live

    def never(*args, **kw):
        raise AssertionError("the body was parsed")

    monkeypatch.setattr(server, "json", types.SimpleNamespace(loads=never))
    big = b'{"step": 0, "pad": "' + b"x" * (server.MAX_BODY_BYTES + 1) + b'"}'
    response = client.post("/api/move", data=big, content_type="application/json")
    assert response.status_code == 413
    assert response.get_json()["error"] == "the request body is larger than 256 KB"


@pytest.mark.parametrize("depth", [17, 1000, 100_000])
def test_json_nested_too_deep_is_refused(therapist_live, depth):
    _, client = therapist_live
    body = '{"step": ' + "[" * depth + "]" * depth + "}"
    response = client.post("/api/level", data=body, content_type="application/json")
    expected = "the request body is nested deeper than 16 levels"
    if len(body) > 256 * 1024:
        assert response.status_code == 413
    else:
        assert (response.status_code, response.get_json()["error"]) == (400, expected)


@pytest.mark.parametrize(
    ("field", "value"),
    [
        ("reaction_time", 2**64),
        ("elapsed_time", 2**64),
        ("elapsed_time", 10**400),
        ("reaction_time", -1),
        ("elapsed_time", 3601),  # the log's bound: once refused only when the journal was written
        ("reaction_time", "1"),
    ],
)
def test_a_bad_time_is_refused_and_the_chosen_level_stays(therapist_live, field, value):
    _, client = therapist_live
    move = {"step": 0, "number": 1, "reaction_time": 1.0, "elapsed_time": 1.0} | {field: value}
    response = client.post("/api/move", json=move)
    assert response.status_code == 400
    assert response.get_json()["error"] == (
        f"{field} must be a number of seconds in 0..3600, got {value!r}"
    )
    live = client.get("/api/state").get_json()["live"]
    assert (live["step"], live["phase"], live["assistance"]["level"]) == (0, "await_move", 4)


def test_a_move_the_journal_refuses_keeps_the_therapist_s_level(therapist_live, monkeypatch):
    controller, client = therapist_live

    def full_disk(session):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(controller.run, "save_live", full_disk)
    with pytest.raises(OSError, match="No space left"):
        controller.time_out(0)
    assert controller.live.step == 0 and controller.live.assistance.level == 4
    monkeypatch.undo()
    post(client, "/api/timeout", {"step": 0})
    assert read_log(controller.run.live_dir / "log.csv", timeout=SMALL.timeout)[
        "assistance"
    ].tolist() == ["lev_4"]


def test_a_questionnaire_score_beyond_64_bits_and_a_long_name_are_refused(
    tmp_path, example_answers
):
    _, client = client_for(tmp_path / "run")
    huge = example_answers | {"correct_at_state": {"beginning": 2**64, "middle": 3, "end": 1}}
    response = client.post("/api/patient", json={"questionnaire": huge})
    assert response.status_code == 400
    assert response.get_json()["error"] == (
        f"questionnaire: correct_at_state.beginning must be a score in 0..5, got {2**64}"
    )
    long = example_answers | {"patient": "P" * 1000}
    response = client.post("/api/patient", json={"questionnaire": long})
    assert response.status_code == 400
    assert response.get_json()["error"] == (
        "questionnaire: patient must be a pseudonym of 1..64 characters, got 1000 characters"
    )
    megabyte = example_answers | {"patient": "P" * 2**20}
    assert client.post("/api/patient", json={"questionnaire": megabyte}).status_code == 413
    assert client.get("/api/state").get_json()["patient"] is None


def test_a_step_of_another_kind_is_refused(therapist_live):
    _, client = therapist_live
    post(client, "/api/timeout", {"step": 0})
    for step in (False, 0.0, "1", None):  # False == 0 and 1.0 == 1 in Python
        response = client.post("/api/level", json={"step": step, "level": 2})
        assert response.status_code == 400, step
        assert response.get_json()["error"] == (
            f"step must be the int of the move being played, got {step!r}"
        )


def test_two_abandons_in_one_second_keep_both_sessions(therapist_live):
    controller, client = therapist_live
    kept = [post(client, "/api/session/abandon", {})["kept_in"]]
    post(client, "/api/session/start", {"kind": "therapist"})
    kept.append(post(client, "/api/session/abandon", {})["kept_in"])
    assert kept[0] != kept[1]
    assert sorted(p.name for p in (controller.run.path / "abandoned").iterdir()) == sorted(
        Path(k).name for k in kept
    )


def test_the_origin_must_match_the_scheme_too(tmp_path):
    _, client = client_for(tmp_path / "run")
    same = client.post(
        "/api/session/start", json={"kind": "x"}, headers={"Origin": "http://localhost"}
    )
    assert same.status_code == 400  # through the check, refused for its kind
    other = client.post(
        "/api/session/start", json={"kind": "x"}, headers={"Origin": "https://localhost"}
    )
    assert other.status_code == 403
    assert other.get_json()["error"] == "cross-origin request from 'https://localhost' refused"


def test_the_run_s_plot_is_drawn_once_per_change_and_outside_the_lock(
    tmp_path, example_answers, monkeypatch
):
    import threading

    from caresser_gym.app import rundir

    _, client = client_for(tmp_path / "run")
    post(client, "/api/patient", {"questionnaire": example_answers})
    play(client, "therapist", np.random.default_rng(7))
    drawn, drawing, release = [], threading.Event(), threading.Event()
    real = rundir.core.plot_run

    def slow_plot(*args, **kw):
        drawn.append(len(args[0]))
        drawing.set()
        assert release.wait(30)
        return real(*args, **kw)

    monkeypatch.setattr(rundir.core, "plot_run", slow_plot)
    first = threading.Thread(target=lambda: client.get("/plots/run.png"))
    first.start()
    assert drawing.wait(30)
    assert client.get("/api/state").status_code == 200  # answered while the plot is drawn
    release.set()
    first.join()
    for _ in range(3):
        response = client.get("/plots/run.png")
        assert response.status_code == 200 and response.data[:4] == b"\x89PNG"
    assert drawn == [1]  # once for the three requests
    play(client, "therapist", np.random.default_rng(8))  # the history changes: drawn again
    assert client.get("/plots/run.png").status_code == 200
    assert drawn == [1, 2]


def test_the_questionnaire_s_draft_is_kept_until_the_patient_is_created(tmp_path, example_answers):
    controller, client = client_for(tmp_path / "run")
    assert client.get("/api/draft").get_json() == {"draft": None}
    half = {"patient": "P-9", "correct_at_attempt": {"att_1": 4}}
    post(client, "/api/draft", {"draft": half})
    assert client.get("/api/draft").get_json() == {"draft": half}
    refused = client.post("/api/draft", json={"draft": [1, 2]})
    assert refused.status_code == 400
    assert refused.get_json()["error"] == "draft must be a JSON object, got list"
    post(client, "/api/patient", {"questionnaire": example_answers})
    assert client.get("/api/draft").get_json() == {"draft": None}
    assert not controller.run.draft_path.exists()
    late = client.post("/api/draft", json={"draft": half})
    assert late.status_code == 400 and "the questionnaire is saved already" in late.text


def test_the_form_offers_the_personas_and_the_server_decides_which_answers_were_changed(
    tmp_path,
):
    from caresser_gym.personas import list_personas, load_persona

    _, client = client_for(tmp_path / "run")
    form = client.get("/api/form").get_json()
    assert [p["key"] for p in form["personas"]] == list_personas()
    assert form["personas"][1]["answers"] == load_persona("mild-dementia").to_dict()
    answers = form["personas"][1]["answers"]
    new = (answers["correct_at_attempt"]["att_2"] + 1) % 6
    sent = answers | {
        "patient": "P-8",
        "correct_at_attempt": answers["correct_at_attempt"] | {"att_2": new},
        # what the browser claims is not what is saved
        "origin": {"persona": "mild-dementia", "edited": ["exercise.rule"]},
    }
    unknown = client.post(
        "/api/patient", json={"questionnaire": sent | {"origin": {"persona": "x", "edited": []}}}
    )
    assert unknown.status_code == 400
    assert unknown.get_json()["error"].startswith("unknown persona 'x'; choices: mci")
    post(client, "/api/patient", {"questionnaire": sent})
    saved = json.loads((tmp_path / "run" / "patient" / "questionnaire.json").read_text())
    assert saved["origin"] == {"persona": "mild-dementia", "edited": ["correct_at_attempt.att_2"]}
    assert saved["correct_at_attempt"]["att_2"] == new and saved["patient"] == "P-8"
