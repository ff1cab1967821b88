"""Exercise adaptation through the app's API (caresser_gym.app.adaptation): the proposal in
the state, a therapist's override dealt and logged, and bad choices named."""

import dataclasses
import json

import numpy as np
import pytest
import references
from app_helpers import play, post

from caresser_gym.app.rundir import Run
from caresser_gym.app.server import Controller, create_app
from caresser_gym.cli import main
from caresser_gym.learning.policy import LearningConfig
from caresser_gym.loop.adaptation import AdaptationConfig
from caresser_gym.loop.caresser import CaresserConfig
from caresser_gym.records.logs import session_log
from caresser_gym.sim.goal import GoalConfig

BUDGET = ["--epochs", "1", "--runs", "20", "--irl-iterations", "30"]
CONFIG = CaresserConfig(
    goal=GoalConfig(epochs=1, runs=20),
    learning=LearningConfig(max_iterations=30),
    adaptation=AdaptationConfig(),
)
"""The loop of ``caresser run --adapt-exercise`` with ``BUDGET`` (the app opens its run)."""


@pytest.fixture
def adaptive_run(tmp_path):
    patient = references.outgrowing_patient(tmp_path / "p")
    run_dir = tmp_path / "run"
    flags = [*BUDGET, "--sessions", "2", "--no-plots", "--quiet", "--adapt-exercise"]
    assert main(["run", "--patient", str(patient), "--out", str(run_dir), *flags]) == 0
    return run_dir


def open_app(run_dir, config=CONFIG):
    controller = Controller(Run(run_dir, 0, config), plots=False)
    return controller, create_app(controller).test_client()


@pytest.mark.slow  # a short caresser run and one update in the app
def test_the_therapist_overrides_the_proposal_and_the_session_plays_his_choice(
    adaptive_run, capsys
):
    capsys.readouterr()
    controller, client = open_app(adaptive_run)
    view = client.get("/api/state").get_json()["exercise"]
    learned = json.loads((adaptive_run / "session_08_to_policy_03" / "learned.json").read_text())
    assert view["proposal"] == learned["adaptation"]
    assert view["proposed"] == learned["adaptation"]["proposed"]
    assert view["rules"][0]["rule"] == "sort_ascending" and view["digits"] == [2, 3, 4]
    for bad, match in (
        ({"rule": "sort_sideways", "digits": 3}, "unknown exercise"),
        ({"rule": "sort_ascending", "digits": 7}, "digits must be one of"),
        ("sort_ascending/2", "exercise must be"),
    ):
        response = client.post("/api/session/start", json={"kind": "robot", "exercise": bad})
        assert response.status_code == 400 and match in response.get_json()["error"]
    response = client.post(
        "/api/session/start",
        json={"kind": "therapist", "exercise": {"rule": "sort_ascending", "digits": 2}},
    )
    assert response.status_code == 400
    # his choice: an easier exercise than the proposal
    choice = {"rule": "sort_ascending", "digits": 2}
    play(client, "robot", np.random.default_rng(3), exercise=choice)
    live = client.get("/api/state").get_json()["live"]
    assert live["board"]["rule"] == "sort_ascending"
    assert all(n < 100 for row in live["board"]["grid"][1:] for n in row)
    post(client, "/api/session/close", {})
    controller.wait()
    step = adaptive_run / "session_09_to_policy_04"
    assert json.loads((step / "played.json").read_text())["exercise"] == choice
    assert session_log(step / "log.csv").exercise == ("sort_ascending", 2)


def test_a_run_without_adaptation_shows_no_choice_and_refuses_one(tmp_path, example_answers):
    _, client = open_app(tmp_path / "run", dataclasses.replace(CONFIG, adaptation=None))
    post(client, "/api/patient", {"questionnaire": example_answers})
    assert client.get("/api/state").get_json()["exercise"] is None
    response = client.post(
        "/api/session/start",
        json={"kind": "therapist", "exercise": {"rule": "sort_ascending", "digits": 2}},
    )
    assert response.status_code == 400
    assert "exercise adaptation" in response.get_json()["error"]
