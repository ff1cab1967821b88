"""Tests of the `caresser` command line: help and version, one-line errors for every class of
bad input, Ctrl-C, printed tables, and the commands end to end."""

import argparse
import json
import os
import re
import signal
import subprocess
import sys
import time
import warnings
from pathlib import Path

import pytest
from budgets import TINY_FLAGS

from caresser_gym import __version__, cli
from caresser_gym.cli import build_parser, main
from caresser_gym.learning.policy import Policy
from caresser_gym.records.logs import LOG_COLUMNS, read_log

TINY_BUDGET = [flag for flag in TINY_FLAGS if flag not in ("--no-plots", "--quiet")]
"""``TINY_FLAGS``' budgets alone: a quick run that still draws and shows its progress bar."""


def one_line_error(capsys, command: str) -> str:
    """The command's stderr, which must be exactly one line ``caresser CMD: error: ...``."""
    lines = [line for line in capsys.readouterr().err.splitlines() if line.strip()]
    assert len(lines) == 1, lines
    assert lines[0].startswith(f"caresser {command}: error: "), lines[0]
    return lines[0]


def subcommands() -> dict[str, argparse.ArgumentParser]:
    parser = build_parser()
    action = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    return dict(action.choices)


# --- help and version ------------------------------------------------------------------------


def test_version_prints_the_package_version(capsys):
    with pytest.raises(SystemExit) as exit_info:
        main(["--version"])
    assert exit_info.value.code == 0
    assert capsys.readouterr().out.strip() == f"caresser {__version__}"


def test_the_program_exits_with_mains_code_once_the_heap_is_frozen(monkeypatch, tmp_path, capsys):
    # `caresser` and `python -m caresser_gym.cli` run program(): main, then gc.freeze() so
    # that the interpreter's last collections skip the libraries' objects (not in this
    # process: a frozen pytest worker would keep its garbage)
    frozen = []
    monkeypatch.setattr(cli.gc, "freeze", lambda: frozen.append(True))
    out = tmp_path / "x.csv"
    monkeypatch.setattr(sys, "argv", ["caresser", "simulate", "--episodes", "0", "--out", str(out)])
    with pytest.raises(SystemExit) as exit_info:
        cli.program()
    assert exit_info.value.code == 2 and frozen == [True]
    assert "--episodes must be a positive int, got 0" in one_line_error(capsys, "simulate")


@pytest.mark.parametrize("command", sorted(subcommands()))
def test_every_option_of_every_command_shows_its_default(command, capsys):
    with pytest.raises(SystemExit) as exit_info:
        main([command, "--help"])
    assert exit_info.value.code == 0
    sub = subcommands()[command]
    for action in sub._actions:
        if not action.option_strings or action.nargs == 0:  # positionals, flags, --help
            continue
        shown = " ".join(sub._get_formatter()._format_action(action).split())
        assert "(default" in shown or "(required)" in shown, (command, shown)


def test_run_help_shows_the_bundled_patient_and_numeric_defaults(capsys):
    with pytest.raises(SystemExit):
        main(["run", "--help"])
    text = " ".join(capsys.readouterr().out.split())
    assert "(default: the bundled patient)" in text and "(default: runs/default)" in text
    assert "robot sessions to play (default: 6)" in text


@pytest.mark.parametrize("command", ["run", "cohort", "app"])
def test_the_loop_options_default_to_the_configs_defaults(command):
    # The CLI states no default of its own: with no option, the configs it builds are the
    # dataclasses' defaults (app also sets the timeout, to the config's default too).
    from caresser_gym.loop.caresser import CaresserConfig

    args = build_parser().parse_args([command])
    assert cli._config(args) == CaresserConfig()
    if command == "app":
        assert args.timeout == CaresserConfig().timeout


def test_the_learning_options_default_to_learning_configs_defaults():
    from caresser_gym.learning.policy import LearningConfig

    assert cli._learning_config(build_parser().parse_args(["learn", "--episodes", "x"])) == (
        LearningConfig()
    )


def test_the_therapist_update_descriptions_cover_the_configs_choices():
    from caresser_gym.loop.caresser import CHOICES

    assert tuple(cli.THERAPIST_UPDATES) == CHOICES["therapist_update"]


# --- one-line errors -------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (
            ["run", "--threshold", "inf"],
            r"argument --threshold: expected a finite number, got 'inf'",
        ),
        (["run", "--temperature", "nan"], r"argument --temperature: expected a finite number"),
        (["run", "--alpha", "1e999"], r"argument --alpha: expected a finite number"),
        (["run", "--epochs", "٣"], r"argument --epochs: expected an integer, got '٣'"),
        (["run", "--runs", "1_0"], r"argument --runs: expected an integer, got '1_0'"),
        (["run", "--sessions", " 2"], r"argument --sessions: expected an integer"),
        (["run", "--seed", "-1"], r"argument --seed: a seed must be an integer >= 0"),
        (["run", "--update", "average"], r"argument --update: invalid choice: 'average'"),
        (
            ["app", "--therapist-update", "teacher"],
            r"argument --therapist-update: invalid choice: 'teacher'",
        ),
        (["cohort", "--mci", "x"], r"argument --mci: expected an integer, got 'x'"),
        (["simulate", "--epsilon=-inf"], r"argument --epsilon: expected a finite number"),
        (["run", "--format", "jpg"], r"argument --format: invalid choice: 'jpg'"),
        (["study", "--dpi", "0"], r"argument --dpi: dpi must be an int in 10\.\.2400, got 0"),
        (["cohort", "--dpi", "3e2"], r"argument --dpi: expected an integer, got '3e2'"),
        (["benchmark", "--dpi", "9999"], r"argument --dpi: dpi must be an int in 10\.\.2400"),
    ],
)
def test_a_malformed_option_is_a_one_line_error_naming_the_flag(argv, message, capsys):
    with pytest.raises(SystemExit) as exit_info:
        main(argv)
    assert exit_info.value.code == 2
    line = one_line_error(capsys, argv[0])
    assert re.search(message, line), line


def _integer_options():
    """(command, flag, action) of every option whose values are integers."""
    parser = build_parser()
    commands = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    for name, sub in commands.choices.items():
        for action in sub._actions:
            if action.type in (int, cli._integer) or isinstance(action.type, cli._AtMost):
                yield name, action.option_strings[-1], action


INTEGER_OPTIONS = [(name, flag) for name, flag, _ in _integer_options()]


def test_every_integer_option_of_every_command_is_bounded():
    assert ("benchmark", "--seeds") in INTEGER_OPTIONS and len(INTEGER_OPTIONS) >= 20
    for name, flag, action in _integer_options():
        assert isinstance(action.type, cli._AtMost), (name, flag)
        assert action.type.maximum == cli.INTEGER_BOUNDS[flag]


def test_the_bounds_are_the_librarys():
    from caresser_gym.baselines.protocol import MAX_BUDGET
    from caresser_gym.studies.kinds import MAX_PATIENTS, MAX_SESSIONS

    bounds = cli.INTEGER_BOUNDS
    assert bounds["--mci"] == bounds["--mild-dementia"] == MAX_PATIENTS
    assert bounds["--sessions"] == MAX_SESSIONS
    assert bounds["--demonstrations"] == bounds["--env-steps"] == MAX_BUDGET


@pytest.mark.parametrize(("command", "flag"), INTEGER_OPTIONS)
@pytest.mark.parametrize("text", ["above", "99999999999999999999", "1_000", "\u0663", "+3"])
def test_an_integer_option_out_of_bounds_or_not_ascii_is_a_one_line_error(
    command, flag, text, capsys
):
    if text == "above":
        text = str(cli.INTEGER_BOUNDS[flag] + 1)
    argv = [command, flag, text]
    if command == "benchmark":
        argv += ["--out", "x"]
    with pytest.raises(SystemExit) as exit_info:
        main(argv)
    assert exit_info.value.code == 2
    line = one_line_error(capsys, command)
    assert f"argument {flag}: expected an integer" in line, line


def test_help_says_every_integer_options_bound(capsys):
    with pytest.raises(SystemExit):
        main(["benchmark", "--help"])
    text = " ".join(capsys.readouterr().out.split())
    assert "seeds per cell (default 10, --quick 2) (at most 1000)" in text


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["run", "--sessions", "-1"], "--sessions must be an int >= 0, got -1"),
        (["run", "--alpha", "2"], r"--alpha must be in \[0, 1\], got 2.0"),
        (["run", "--threshold", "-1"], "--threshold must be >= 0, got -1.0"),
        (["run", "--irl-iterations", "0"], "--irl-iterations must be a positive int, got 0"),
        (["run", "--temperature", "0", "--stochastic"], "--temperature must be > 0, got 0.0"),
        (["run", "--discount", "1.5"], r"--discount must be in \(0, 1\], got 1.5"),
        (["run", "--epsilon", "1.1"], r"--epsilon must be in \[0, 1\], got 1.1"),
        (["cohort", "--mci", "-1"], "--mci must be an int >= 0, got -1"),
        (
            ["cohort", "--mci", "0", "--mild-dementia", "0"],
            r"--mci \+ --mild-dementia must be a positive int, got 0",
        ),
        (["cohort", "--sessions", "1"], "--sessions must be an int >= 2, got 1"),
        (["simulate", "--episodes", "0"], "--episodes must be a positive int, got 0"),
    ],
)
def test_a_setting_out_of_range_is_a_one_line_error_naming_the_flag(
    argv, message, tmp_path, capsys
):
    out = tmp_path / ("x.csv" if argv[0] == "simulate" else "out")
    assert main([*argv, "--out", str(out)]) == 2
    line = one_line_error(capsys, argv[0])
    assert re.search(message, line), line
    assert not out.exists() or not any(out.iterdir())


def test_output_paths_that_cannot_be_written_are_one_line_errors(tmp_path, capsys):
    a_file = tmp_path / "file"
    a_file.write_text("keep")
    a_dir = tmp_path / "dir"
    a_dir.mkdir()
    cases = [
        (["run", "--out", ""], "--out must name a directory, got ''"),
        (["run", "--out", str(a_file)], f"--out '{a_file}' is a file, not a directory"),
        (["run", "--out", str(a_file / "sub")], "cannot be created: .* is a file"),
        (["run", "--out", "/proc/caresser/run"], "--out '/proc/caresser/run' cannot be written"),
        (["cohort", "--out", str(a_file)], "is a file, not a directory"),
        (["simulate", "--out", ""], "--out must name a file, got ''"),
        (["simulate", "--out", str(a_dir)], f"--out '{a_dir}' is a directory, not a file"),
        (["learn", "--episodes", "e.csv", "--out", str(a_file)], "is a file, not a directory"),
        (["learn", "--episodes", "e.csv", "--out", ""], "--out must name a directory"),
    ]
    for argv, message in cases:
        assert main(argv) == 2, argv
        line = one_line_error(capsys, argv[0])
        assert re.search(message, line), (argv, line)
    assert a_file.read_text() == "keep" and list(a_dir.iterdir()) == []


def test_bad_input_files_are_one_line_errors_naming_the_file(tmp_path, capsys):
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps({"format": "caresser-questionnaire/1"}))
    assert main(["simulate", "--patient", str(bad), "--out", str(tmp_path / "x.csv")]) == 2
    assert "lacks the question group" in one_line_error(capsys, "simulate")
    assert main(["learn", "--episodes", str(tmp_path / "missing.csv")]) == 2
    assert "missing.csv' does not exist" in one_line_error(capsys, "learn")
    assert main(["learn", "--episodes", str(tmp_path)]) == 2
    assert "is a directory, not a file" in one_line_error(capsys, "learn")
    deep = tmp_path / "deep.json"
    deep.write_text("[" * 100_000 + "]" * 100_000)
    assert main(["simulate", "--patient", str(deep), "--out", str(tmp_path / "x.csv")]) == 2
    assert "deep.json' nests arrays or objects deeper than 32" in one_line_error(capsys, "simulate")
    assert main(["run", "--patient", str(tmp_path / "nowhere"), "--out", str(tmp_path / "r")]) == 2
    assert "--patient '" in one_line_error(capsys, "run")


def test_learn_on_a_header_only_log_fails_and_overwrites_nothing(tmp_path, capsys):
    header_only = tmp_path / "header.csv"
    header_only.write_text(",".join(LOG_COLUMNS) + "\n")
    out = tmp_path / "learned"
    out.mkdir()
    (out / "reward.csv").write_text("previous reward")
    (out / "policy.json").write_text("previous policy")
    assert main(["learn", "--episodes", str(header_only), "--out", str(out)]) == 2
    assert "header.csv' has no moves" in one_line_error(capsys, "learn")
    assert (out / "reward.csv").read_text() == "previous reward"
    assert (out / "policy.json").read_text() == "previous policy"


def test_an_operating_system_error_is_one_line_and_exit_code_1(monkeypatch, tmp_path, capsys):
    def refuse(*args, **kwargs):
        raise PermissionError(13, "Permission denied", str(tmp_path / "run" / "x"))

    monkeypatch.setattr("caresser_gym.studies.rundir.run_patient_study", refuse)
    assert main(["run", "--out", str(tmp_path / "run")]) == 1
    assert one_line_error(capsys, "run").endswith(f"Permission denied: '{tmp_path}/run/x'")


def test_ctrl_c_exits_130_saying_whether_a_rerun_resumes(monkeypatch, tmp_path, capsys):
    def interrupt(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr("caresser_gym.studies.rundir.run_patient_study", interrupt)
    assert main(["run", "--out", str(tmp_path / "run"), "--quiet"]) == 130
    assert capsys.readouterr().err.splitlines() == [
        "caresser run: interrupted; rerun the same command to resume"
    ]
    monkeypatch.setattr("caresser_gym.sim.goal.run_goal", interrupt)
    assert main(["simulate", "--out", str(tmp_path / "e.csv")]) == 130
    assert capsys.readouterr().err.splitlines() == ["caresser simulate: interrupted"]


def test_printed_tables_show_a_dash_where_a_row_has_no_value(capsys):
    import pandas as pd

    frame = pd.DataFrame(
        {
            "phase": ["therapist", "robot"],
            "session": [1, 2],
            "policy": pd.array([None, 1], dtype="Int64"),
            "rating": [float("nan"), 4.5],
        }
    )
    cli._print_table(frame, cli.SUMMARY_COLUMNS)
    text = capsys.readouterr().out
    assert "NaN" not in text and "<NA>" not in text
    assert text.splitlines()[1].split() == ["therapist", "1", "-", "-"]
    assert text.splitlines()[2].split() == ["robot", "2", "1", "4.50"]


FIGURE_COMMANDS = {
    "run": [],
    "update": ["RUN", "LOG.csv"],
    "cohort": [],
    "study": [],
    "benchmark": ["--out", "OUT"],
}
"""Every command that draws, with the arguments it requires."""


@pytest.mark.parametrize("command", sorted(FIGURE_COMMANDS))
def test_every_command_that_draws_takes_format_and_dpi(command):
    from caresser_gym.figures import FIGURE_FORMATS, FigureOutput

    assert cli.FIGURE_FORMATS == FIGURE_FORMATS  # the parser's copy of the library's list
    parse = build_parser().parse_args
    args = parse([command, *FIGURE_COMMANDS[command], "--format", "svg", "--dpi", "300"])
    assert cli.figure_output(args) == FigureOutput(format="svg", dpi=300)
    default = parse([command, *FIGURE_COMMANDS[command]])
    assert cli.figure_output(default) == FigureOutput()  # PNG at 100 dpi


def test_the_commands_that_draw_are_those_with_figure_options():
    drawing = {
        name
        for name, sub in subcommands().items()
        if any("--format" in action.option_strings for action in sub._actions)
    }
    assert drawing == set(FIGURE_COMMANDS)


# --- the commands end to end -----------------------------------------------------------------


@pytest.mark.slow
def test_run_prints_the_session_table_and_writes_steps_and_plots(tmp_path, capsys):
    out = tmp_path / "run"
    figures = ["--format", "pdf", "--dpi", "72"]
    assert main(["run", "--out", str(out), "--sessions", "2", *TINY_BUDGET, *figures]) == 0
    captured = capsys.readouterr()
    printed = captured.out
    assert "CARESSER sessions" in captured.err and "3/3" in captured.err  # the progress bar
    assert "therapist" in printed and "robot" in printed and "rating" in printed
    assert "NaN" not in printed and "<NA>" not in printed
    assert [p.name for p in (out / "plots").iterdir()] == ["run.pdf"]  # --format pdf
    assert (out / "plots" / "run.pdf").read_bytes()[:5] == b"%PDF-"
    assert (out / "session_08_to_policy_03" / "policy.json").is_file()
    assert (out / "summary.csv").is_file()
    assert (
        "offline_to_policy_01/ .. session_08_to_policy_03/, summary.csv, plots/run.pdf" in printed
    )


@pytest.mark.slow
def test_update_folds_a_log_into_an_offline_run_and_refuses_the_same_session_twice(
    tiny_run, tmp_path, capsys
):
    simulated, real = tiny_run, tmp_path / "real"  # the simulated run is only read
    assert main(["run", "--out", str(real), "--sessions", "0", *TINY_FLAGS]) == 0
    assert "CARESSER sessions" not in capsys.readouterr().err  # --quiet: no progress bar
    log = simulated / "session_07_to_policy_02" / "log.csv"
    assert main(["update", str(real), str(log), "--no-plots"]) == 0
    printed = capsys.readouterr().out
    assert "session 7 folded in" in printed and "session_07_to_policy_02/policy.json" in printed
    assert "NaN" not in printed
    step = real / "session_07_to_policy_02"
    assert (step / "policy.json").read_bytes() == (log.parent / "policy.json").read_bytes()
    before = {p: p.read_bytes() for p in real.rglob("*") if p.is_file()}
    assert main(["update", str(real), str(log)]) == 2
    assert "the run's next session is 8" in one_line_error(capsys, "update")
    assert {p: p.read_bytes() for p in real.rglob("*") if p.is_file()} == before


@pytest.mark.slow
def test_a_frozen_run_and_its_update_play_the_offline_policy_in_every_session(tmp_path, capsys):
    simulated, real = tmp_path / "simulated", tmp_path / "real"
    frozen = ["--update", "frozen", *TINY_FLAGS]
    assert main(["run", "--out", str(simulated), "--sessions", "2", *frozen]) == 0
    assert main(["run", "--out", str(real), "--sessions", "0", *frozen]) == 0
    log = simulated / "session_07_to_policy_02" / "log.csv"
    assert main(["update", str(real), str(log), "--no-plots"]) == 0
    capsys.readouterr()
    offline = (simulated / "offline_to_policy_01" / "policy.json").read_bytes()
    steps = [simulated / "session_07_to_policy_02", simulated / "session_08_to_policy_03"]
    steps.append(real / "session_07_to_policy_02")
    for step in steps:
        assert (step / "policy.json").read_bytes() == offline, step
        assert json.loads((step / "learned.json").read_text())["validation"].startswith("frozen")
    assert json.loads((real / "config.json").read_text())["config"]["update"] == "frozen"


def test_simulate_then_learn_round_trip(tmp_path, capsys):
    episodes = tmp_path / "episodes.csv"
    argv = ["simulate", "--episodes", "40", "--mode", "help", "--out", str(episodes)]
    assert main([*argv, "--seed", "3"]) == 0
    log = read_log(episodes)
    assert log["session"].nunique() == 40
    out = tmp_path / "learned"
    argv = ["learn", "--episodes", str(episodes), "--out", str(out), "--irl-iterations", "200"]
    assert main(argv) == 0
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


# --- processes: interrupted, killed, side by side --------------------------------------------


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


def caresser(*argv: str, **kwargs) -> subprocess.Popen:
    """``caresser ARGV`` in a new process that runs the caresser_gym this process imported: the
    checkout, or the installed package (CI), whose runs record another patient path. The tests
    compare such a process's runs with runs of ``main`` in this process."""
    home = Path(cli.__file__).resolve().parents[1]
    env = os.environ | {"PYTHONPATH": str(home)}
    return subprocess.Popen(
        [sys.executable, "-m", "caresser_gym.cli", *argv],
        cwd=kwargs.pop("cwd", home),  # `python -m` puts its directory first on the path
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        **kwargs,
    )


def wait_for(path: Path, process: subprocess.Popen, timeout: float = 300) -> None:
    deadline = time.monotonic() + timeout
    while not path.exists():
        assert process.poll() is None, process.communicate()
        assert time.monotonic() < deadline, f"{path} did not appear"
        time.sleep(0.05)


@pytest.mark.slow
def test_a_second_run_is_refused_naming_the_first_and_ctrl_c_exits_130_and_the_rerun_resumes(
    tmp_path, capsys
):
    """Two runs into one directory: the second is refused in one line naming the first, which
    goes on; Ctrl-C then stops the first with exit code 130 and one line, and rerunning the
    same command resumes it. One process plays the first run for both checks: each of its own
    would pay Python's start-up and loading the compiled programs again."""
    # A hundred sessions after the first step: with a warm compilation cache a tiny session
    # takes a few tens of ms: six once finished before the interrupt reached them, and thirty
    # once did in a fresh-clone CI run.
    out = tmp_path / "run"
    argv = ["run", "--out", str(out), "--sessions", "100", *TINY_FLAGS]
    process = caresser(*argv)
    wait_for(out / ".lock", process)
    process.send_signal(signal.SIGSTOP)  # holding the lock, whatever the machine's speed
    try:  # the second run is this process: another process than the first, as a shell's is
        code = main(argv)
    finally:
        process.send_signal(signal.SIGCONT)
    assert code == 1
    line = one_line_error(capsys, "run")
    assert f"caresser run: error: directory '{out}' is locked by process {process.pid}" in line
    # The first run goes on after the refusal: it writes its first step, and is interrupted.
    wait_for(out / "offline_to_policy_01", process)
    process.send_signal(signal.SIGINT)
    _, err = process.communicate(timeout=120)
    assert process.returncode == 130, (process.returncode, err[-2000:])
    lines = [
        line for line in err.splitlines() if "Warning" not in line and "irl.mce_irl" not in line
    ]
    assert lines[-1] == "caresser run: interrupted; rerun the same command to resume"
    assert "Traceback" not in err
    # The rerun in this process: resuming is the library's, not the interrupted process's.
    assert main(argv) == 0
    assert (out / "session_106_to_policy_101" / "learned.json").is_file()
    assert not [p for p in out.rglob("*") if p.name.endswith(".tmp") or p.name == ".lock"]


def wait_until_it_holds_the_lock(folder: Path, process: subprocess.Popen) -> None:
    """Wait until ``folder``'s lock file names ``process`` (a killed run leaves its file) or
    ``process`` has ended."""
    from caresser_gym.records.lock import read_owner

    deadline = time.monotonic() + 300
    while process.poll() is None:
        owner = read_owner(folder)
        if owner is not None and owner.pid == process.pid:
            return
        assert time.monotonic() < deadline, f"{process.pid} did not lock {folder}"
        time.sleep(0.02)


def files(folder: Path) -> dict[str, bytes]:
    return {
        str(p.relative_to(folder)): p.read_bytes()
        for p in sorted(folder.rglob("*"))
        if p.is_file() and p.name != ".lock"
    }


def temporaries(folder: Path) -> list[Path]:
    return [p for p in folder.rglob("*") if p.name.endswith(".tmp")]


@pytest.mark.slow
def test_runs_killed_at_random_points_resume_to_the_uninterrupted_bytes(tmp_path):
    import random

    argv = ["run", "--sessions", "2", "--seed", "3", *TINY_FLAGS]
    # The uninterrupted run, and below the rerun that finishes the killed one, run in this
    # process: only the kills need processes of their own (each pays Python's start-up).
    reference = tmp_path / "reference"
    start = time.monotonic()
    assert main([*argv, "--out", str(reference)]) == 0
    duration = time.monotonic() - start
    rng = random.Random(0)
    out = tmp_path / "killed"
    left_behind = 0
    # Three kills, then the rerun: in a write, at a random moment, in a write again. A kill at
    # the first temporary entry left it behind in 6 of 6 tries (the process is still writing
    # it: mkstemp, the JSON, fsync); the second such kill keeps `left_behind > 0` from hanging
    # on one race, and a fourth kill would only pay one more start-up.
    for trial in range(3):
        process = caresser(*argv, "--out", str(out))
        if trial % 2:  # at a random moment of its work (it locks the folder once imported)
            wait_until_it_holds_the_lock(out, process)
            # up to twice this warm process's run: a new one loads its programs from the cache
            deadline = time.monotonic() + rng.uniform(0, 2 * duration)
            while time.monotonic() < deadline and process.poll() is None:
                time.sleep(0.02)
        else:  # in the middle of a write: as soon as a temporary entry appears
            while process.poll() is None and not (out.is_dir() and temporaries(out)):
                time.sleep(0.005)
        process.kill()
        process.communicate()
        left_behind += len(temporaries(out)) if out.is_dir() else 0
        if out.is_dir():  # every step folder there is complete: written whole or not at all
            for step in [*out.glob("offline_*"), *out.glob("session_*")]:
                assert (step / "learned.json").is_file(), step
    assert main([*argv, "--out", str(out)]) == 0
    assert files(out) == files(reference)
    assert temporaries(out) == [] and not (out / ".lock").exists()
    assert left_behind > 0  # some kill did land in a write, so removal was exercised


# --- the reproducers of the hardening issue: each exits non-zero with one line and leaves
# --- every file as it was


def snapshot(*paths: Path) -> dict[str, bytes | None]:
    """The bytes of every file under ``paths`` (the lock and temporaries aside)."""
    out: dict[str, bytes | None] = {}
    for path in paths:
        if path.is_dir():
            out |= {str(p): p.read_bytes() for p in sorted(path.rglob("*")) if p.is_file()}
            out[str(path)] = b"<dir>"
        else:
            out[str(path)] = path.read_bytes() if path.is_file() else None
    return {k: v for k, v in out.items() if not k.endswith((".lock", ".tmp"))}


def refused(capsys, argv: list[str], names: str, *protect: Path) -> str:
    """Run ``caresser ARGV``: a non-zero exit, one error line naming ``names``, files intact."""
    before = snapshot(*protect)
    try:
        code = main(argv)
    except SystemExit as exit_info:  # argparse's own errors
        code = exit_info.code
    assert code not in (0, None), argv
    line = one_line_error(capsys, argv[0])
    assert names in line, (argv, line)
    assert snapshot(*protect) == before, argv
    return line


def test_fresh_on_a_directory_that_is_not_a_run_deletes_nothing(tmp_path, capsys):
    thesis = tmp_path / "x"
    thesis.mkdir()
    (thesis / "thesis.txt").write_text("keep")
    refused(capsys, ["run", "--out", str(thesis), "--fresh", *TINY_FLAGS], "--fresh", thesis)
    refused(capsys, ["run", "--out", str(thesis), *TINY_FLAGS], "--out", thesis)


def test_fresh_with_an_empty_out_deletes_nothing_in_the_current_directory(
    tmp_path, capsys, monkeypatch
):
    (tmp_path / "notes.txt").write_text("keep")
    monkeypatch.chdir(tmp_path)
    refused(capsys, ["run", "--out", "", "--fresh", *TINY_FLAGS], "--out", tmp_path)


def test_paths_that_cannot_be_used_are_one_line_errors_that_change_nothing(tmp_path, capsys):
    a_file = tmp_path / "file"
    a_file.write_text("keep")
    a_dir = tmp_path / "dir"
    a_dir.mkdir()
    (a_dir / "x").write_text("keep")
    cases = [
        (["run", "--out", str(a_file), *TINY_FLAGS], "--out"),  # was FileExistsError
        (["run", "--out", "/proc/caresser/run", *TINY_FLAGS], "--out"),  # was FileNotFoundError
        (["run", "--out", "/sys/caresser", *TINY_FLAGS], "--out"),  # was PermissionError
        (["run", "--out", str(a_file / "sub"), *TINY_FLAGS], "--out"),
        (["simulate", "--episodes", "2", "--out", str(a_dir)], "--out"),
        (["simulate", "--episodes", "2", "--out", ""], "--out"),
        (["learn", "--episodes", str(a_dir)], str(a_dir)),  # was IsADirectoryError
        (["update", str(a_file), str(a_file)], str(a_file)),
    ]
    for argv, names in cases:
        refused(capsys, argv, names, a_file, a_dir)


def test_deeply_nested_or_huge_json_is_a_one_line_error_naming_the_file(tmp_path, capsys):
    from caresser_gym.patients.profile import default_patient_dir

    deep = tmp_path / "deep.json"
    deep.write_text("[" * 100_000 + "]" * 100_000)  # was RecursionError
    out = tmp_path / "x.csv"
    refused(capsys, ["simulate", "--patient", str(deep), "--out", str(out)], "deep.json", out)
    answers = json.loads((default_patient_dir() / "questionnaire.json").read_text())
    answers["correct_at_attempt"]["att_1"] = "__HUGE__"
    huge = tmp_path / "huge.json"
    huge.write_text(json.dumps(answers).replace('"__HUGE__"', "9" * 5000))
    refused(capsys, ["simulate", "--patient", str(huge), "--out", str(out)], "huge.json", out)


def test_a_cohort_of_no_patient_or_a_negative_count_is_refused(tmp_path, capsys):
    out = tmp_path / "c"
    refused(capsys, ["cohort", "--mci", "0", "--mild-dementia", "0", "--out", str(out)], "--mci")
    refused(capsys, ["cohort", "--mci", "-1", "--out", str(out)], "--mci")
    refused(capsys, ["cohort", "--mild-dementia", "-2", "--out", str(out)], "--mild-dementia")
    assert not out.exists() or not any(out.iterdir())


def test_infinite_settings_are_refused_naming_the_flag(tmp_path, capsys):
    out = tmp_path / "r"
    for flag in ("--threshold", "--temperature", "--alpha", "--epsilon", "--discount"):
        refused(capsys, ["run", flag, "inf", "--out", str(out), *TINY_FLAGS], flag)
    assert not out.exists()


@pytest.fixture(scope="module")
def tiny_run(tmp_path_factory):
    """A run directory of one robot session at tiny budgets: read, or copied and tampered with."""
    out = tmp_path_factory.mktemp("tiny") / "run"
    assert main(["run", "--out", str(out), "--sessions", "1", *TINY_FLAGS]) == 0
    return out


def copy_of(run: Path, tmp_path: Path) -> Path:
    import shutil

    return Path(shutil.copytree(run, tmp_path / "run"))


@pytest.mark.slow
@pytest.mark.parametrize(
    "argv",
    [["--patient", "/nonexistent"], ["--threshold", "-1"], ["--epochs", "0"], ["--seed=-1"]],
)
def test_fresh_with_a_bad_input_leaves_the_earlier_run_as_it_was(tiny_run, tmp_path, capsys, argv):
    run = copy_of(tiny_run, tmp_path)
    names = argv[0].split("=")[0]
    refused(capsys, ["run", "--out", str(run), "--fresh", *TINY_FLAGS, *argv], names, run)


@pytest.mark.slow
def test_tampered_run_files_are_one_line_errors_naming_the_file_and_nothing_changes(
    tiny_run, tmp_path, capsys
):
    deep = "[" * 100_000 + "]" * 100_000
    step = "session_07_to_policy_02"
    for name, text in [
        ("config.json", deep),
        (f"{step}/policy.json", deep),
        (f"{step}/profile.json", deep),
        (f"{step}/profile.json", '{"name": "x", "age": 80}'),
        (f"{step}/played.json", '{"session": 1e999}'),
    ]:
        run = copy_of(tiny_run, tmp_path / name.replace("/", "-") / str(len(text)))
        (run / name).write_text(text)
        argv = ["run", "--out", str(run), "--sessions", "1", *TINY_FLAGS]
        refused(capsys, argv, Path(name).name, run)
    # A policy file that disagrees with itself: a repeated state (on resume the last one won
    # and changed the session played), a fractional state, n_states as text.
    policy = json.loads((tiny_run / step / "policy.json").read_text())
    repeated = json.loads(json.dumps(policy))
    repeated["states"][3] = dict(repeated["states"][4])
    fractional = json.loads(json.dumps(policy))
    fractional["states"][0]["state"] = 0.7
    text_count = policy | {"n_states": str(policy["n_states"])}
    for i, document in enumerate([repeated, fractional, text_count]):
        run = copy_of(tiny_run, tmp_path / f"policy-{i}")
        (run / step / "policy.json").write_text(json.dumps(document))
        refused(
            capsys, ["run", "--out", str(run), "--sessions", "1", *TINY_FLAGS], "policy.json", run
        )


@pytest.mark.slow
def test_a_run_directory_held_by_another_run_is_refused_in_one_line(tiny_run, tmp_path, capsys):
    from caresser_gym.records.lock import acquire

    run = copy_of(tiny_run, tmp_path)
    with acquire(run, command="caresser run"):
        line = refused(capsys, ["run", "--out", str(run), "--fresh", *TINY_FLAGS], str(run), run)
    assert f"is locked by process {os.getpid()} (caresser run)" in line
