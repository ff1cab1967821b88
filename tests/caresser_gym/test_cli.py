"""Tests of the `caresser` command line."""

import json
import warnings

import pytest

from caresser_gym.cli import build_parser, main
from caresser_gym.learning.policy import Policy
from caresser_gym.records.logs import read_log

FAST = ["--epochs", "1", "--runs", "20", "--irl-iterations", "200"]


@pytest.mark.parametrize("command", ["run", "cohort", "simulate", "learn"])
def test_every_command_has_help_that_mentions_seed(command, capsys):
    with pytest.raises(SystemExit) as exit_info:
        main([command, "--help"])
    assert exit_info.value.code == 0
    assert "--seed" in capsys.readouterr().out


@pytest.mark.slow
def test_run_prints_the_session_table_and_writes_artefacts_and_plots(tmp_path, capsys):
    out = tmp_path / "run"
    assert main(["run", "--out", str(out), "--sessions", "2", "--quiet", *FAST]) == 0
    printed = capsys.readouterr().out
    assert "therapist" in printed and "robot" in printed and "rating" in printed
    assert (out / "plots" / "run.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert (out / "session_02" / "policy.json").is_file()
    assert (out / "summary.csv").is_file()


def test_simulate_then_learn_round_trip(tmp_path, capsys):
    episodes = tmp_path / "episodes.csv"
    assert (
        main(
            [
                "simulate",
                "--episodes",
                "40",
                "--mode",
                "help",
                "--out",
                str(episodes),
                "--seed",
                "3",
            ]
        )
        == 0
    )
    log = read_log(episodes)
    assert log["session"].nunique() == 40
    out = tmp_path / "learned"
    assert (
        main(["learn", "--episodes", str(episodes), "--out", str(out), "--irl-iterations", "200"])
        == 0
    )
    policy = Policy.load(out / "policy.json")
    assert policy.probabilities.shape == (61, 7)
    assert (out / "reward.csv").read_text().startswith("state,lev_0")
    assert "MCE-IRL on 40 episodes" in capsys.readouterr().out


def test_learn_says_on_stderr_when_mce_irl_does_not_converge(tmp_path, capsys):
    episodes = tmp_path / "episodes.csv"
    main(["simulate", "--episodes", "20", "--out", str(episodes), "--seed", "1"])
    capsys.readouterr()
    out = tmp_path / "learned"
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # irl's own ConvergenceWarning is replaced, not repeated
        code = main(
            ["learn", "--episodes", str(episodes), "--out", str(out), "--irl-iterations", "2"]
        )
    assert code == 0
    captured = capsys.readouterr()
    assert "did not converge after 2 iterations" in captured.out
    assert "warning: MCE-IRL did not converge within --irl-iterations 2" in captured.err
    assert "Raise --irl-iterations" in captured.err
    assert (out / "policy.json").is_file()


def test_simulate_is_reproducible_under_a_seed(tmp_path):
    first, second = tmp_path / "a.csv", tmp_path / "b.csv"
    for path in (first, second):
        main(["simulate", "--episodes", "10", "--out", str(path), "--seed", "5"])
    assert first.read_bytes() == second.read_bytes()


def test_bad_input_gives_an_error_message_and_exit_code_2(tmp_path, capsys):
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps({"format": "caresser-questionnaire/1"}))
    assert main(["simulate", "--patient", str(bad), "--out", str(tmp_path / "x.csv")]) == 2
    err = capsys.readouterr().err
    assert "caresser simulate: error:" in err and "lacks the question group" in err
    assert main(["learn", "--episodes", str(tmp_path / "missing.csv")]) == 2
    assert "does not exist" in capsys.readouterr().err


def test_unknown_options_are_rejected_by_argparse():
    with pytest.raises(SystemExit) as exit_info:
        build_parser().parse_args(["run", "--update", "average"])
    assert exit_info.value.code == 2


def test_simulate_writes_the_same_episodes_as_a_minari_dataset(tmp_path, monkeypatch, capsys):
    minari = pytest.importorskip("minari")
    from caresser_gym.records.episodes import Episodes

    monkeypatch.setenv("MINARI_DATASETS_PATH", str(tmp_path / "minari"))
    out = tmp_path / "episodes.csv"
    args = ["simulate", "--episodes", "12", "--out", str(out), "--seed", "4"]
    assert main([*args, "--minari", "caresser/cli-goal-v0"]) == 0
    assert "Minari dataset caresser/cli-goal-v0 ->" in capsys.readouterr().out
    dataset = minari.load_dataset("caresser/cli-goal-v0")
    assert dataset.total_episodes == 12
    moves = read_log(out).groupby("session").size().to_numpy()
    again = Episodes.from_minari(dataset)
    assert again.n_episodes == 12
    assert [len(episode.rewards) for episode in dataset.iterate_episodes()] == list(moves)
    # The same id twice, and an id that is not Minari's, are refused before any work.
    assert main([*args, "--minari", "caresser/cli-goal-v0"]) == 2
    assert "already exists" in capsys.readouterr().err
    assert main([*args, "--minari", "no version"]) == 2
    assert "must be (namespace/)name-v<version>" in capsys.readouterr().err
