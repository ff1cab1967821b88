"""Tests of caresser_gym.baselines.benchmark and ``caresser benchmark``: the grids and their
example specs, and the command end to end at a tiny budget (results, summary, plots,
histories, TensorBoard logs, resuming)."""

from __future__ import annotations

import contextlib
import importlib.util
import io
import json
import shutil
import sys
from pathlib import Path

import pandas as pd
import pytest

from caresser_gym.baselines import benchmark
from caresser_gym.cli import main
from caresser_gym.sweep import load_spec, parse_spec

EXAMPLES = Path(__file__).resolve().parents[3] / "examples" / "sweeps"
REQUIRED = [
    "task",
    "method",
    "regime",
    "seed",
    "budget",
    "env_steps",
    "demonstrations",
    "return",
    "normalised_return",
    "epic",
    "starc",
    "action_match",
    "train_seconds",
]
TINY = benchmark.Grid(
    settings=(("frozenlake", "env", "soft-optimal"),),
    demonstrations=(3,),
    env_steps=(300,),
    rl_methods=("q_learning", "a2c"),
    seeds=2,
    name="tiny",
)


def test_the_example_specs_are_the_default_and_full_grids():
    for name, grid in (
        ("benchmark.toml", benchmark.DEFAULT),
        ("benchmark-full.toml", benchmark.FULL),
    ):
        assert load_spec(EXAMPLES / name).sha256() == parse_spec(benchmark.grid_spec(grid)).sha256()
    assert benchmark.DEFAULT.seeds >= 10 and benchmark.FULL.seeds >= 10


def test_a_grid_crosses_every_setting_with_every_method_in_every_regime():
    spec = parse_spec(benchmark.grid_spec(TINY))
    cells = spec.cells()
    # Per setting and seed: 2 IRL regimes + BC at 1 N, explored-model + 2 RL at 1 K, 3 references.
    assert len(cells) == 2 * (3 + 3 + 3)
    kinds = {(c.params["method"], c.params["regime"], c.params["budget"]) for c in cells}
    assert ("mce_irl", "explored-model", 300) in kinds and ("bc", "demonstrations", 3) in kinds
    assert {c.params["task"] for c in cells} == {"frozenlake"}
    parsed = parse_spec(benchmark.grid_spec(TINY.with_options(seeds=3, tensorboard="tb")))
    assert {c.params["tensorboard"] for c in parsed.cells()} == {"tb"}
    assert len(parsed.cells()) == 27


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"settings": ()}, r"settings must name at least one"),
        ({"seeds": 0}, r"seeds must be >= 1, got 0"),
        ({"rl_methods": ("sac",)}, r"rl_methods must be from"),
        ({"demonstrations": ()}, r"demonstrations must be positive ints, got \[\]"),
        ({"env_steps": (100, 0)}, r"env_steps must be positive ints, got \[100, 0\]"),
        ({"settings": (("pong", "env", "soft-optimal"),)}, r"task must be 'caresser-default'"),
        ({"settings": (("frozenlake", "learnt", "soft-optimal"),)}, r"ground_truth must be one"),
        ({"settings": (("frozenlake", "env", "oracle"),)}, r"expert must be one of"),
        (
            {"settings": (("frozenlake", "therapist", "therapist"),)},
            r"ground_truth 'therapist' needs a Caresser task, got task 'frozenlake'",
        ),
        ({"settings": (("frozenlake", "env"),)}, r"a setting must be \(task, ground truth"),
    ],
)
def test_bad_grids_are_refused(kwargs, match):
    arguments = {"settings": TINY.settings, "demonstrations": (3,), "env_steps": (10,)} | kwargs
    with pytest.raises(ValueError, match=match):
        benchmark.Grid(**arguments)


def test_a_grid_cut_on_the_command_line_keeps_the_rest_and_says_so_in_its_name():
    cut = benchmark.DEFAULT.with_options(
        settings=[benchmark.parse_setting("frozenlake:env:soft-optimal")], env_steps=[1_000]
    )
    assert cut.settings == (("frozenlake", "env", "soft-optimal"),) and cut.env_steps == (1_000,)
    assert cut.demonstrations == benchmark.DEFAULT.demonstrations and cut.seeds == 10
    assert cut.name == "IRL vs RL, the default grid, with its settings and env steps changed"
    same = benchmark.DEFAULT.with_options(env_steps=list(benchmark.DEFAULT.env_steps))
    assert same == benchmark.DEFAULT
    fewer = benchmark.DEFAULT.with_options(rl_methods=["ppo"])
    assert fewer.rl_methods == ("ppo",) and fewer.name.endswith("with its RL methods changed")


def test_a_grid_with_another_irl_policy_says_so_and_gives_it_to_every_cell():
    planned = TINY.with_options(irl_policy="time-dependent")
    assert planned.name == "tiny, MCE-IRL playing its time-dependent policy"
    cells = parse_spec(benchmark.grid_spec(planned)).cells()
    assert {c.params["irl_policy"] for c in cells} == {"time-dependent"}
    cells = parse_spec(benchmark.grid_spec(TINY)).cells()
    assert {c.params["irl_policy"] for c in cells} == {"stationary"}
    with pytest.raises(ValueError, match=r"irl_policy must be one of .*, got 'greedy'"):
        parse_spec(benchmark.grid_spec(TINY.with_options(irl_policy="greedy")))


def test_a_grid_with_another_expert_rationality_says_so_and_gives_it_to_every_cell(capsys):
    sharper = TINY.with_options(rationality=3.0)
    assert sharper.name == "tiny, soft-optimal experts of beta 3"
    cells = parse_spec(benchmark.grid_spec(sharper)).cells()
    assert {c.params["rationality"] for c in cells} == {3.0}
    assert {c.params["rationality"] for c in parse_spec(benchmark.grid_spec(TINY)).cells()} == {
        None
    }
    assert main(["benchmark", "--out", "unused", "--quick", "--rationality", "0"]) == 2
    assert capsys.readouterr().err.strip() == (
        "caresser benchmark: error: --rationality must be > 0, got 0.0"
    )


def test_the_command_line_offers_every_rl_method():
    from caresser_gym import cli

    assert cli._RL_METHODS == benchmark.RL_METHODS


def test_the_command_line_offers_every_irl_policy_with_the_same_default():
    from caresser_gym import cli
    from caresser_gym.baselines import CellSettings
    from caresser_gym.baselines.regimes import IRL_POLICIES

    assert cli._IRL_POLICIES == tuple(IRL_POLICIES)
    assert cli._IRL_POLICIES[0] == CellSettings().irl_policy


@pytest.mark.parametrize(
    ("text", "match"),
    [
        ("frozenlake:env", r"a setting must be TASK:GROUND_TRUTH:EXPERT, got 'frozenlake:env'"),
        ("cliffwalking:therapist:therapist", r"ground_truth 'therapist' needs a Caresser task"),
    ],
)
def test_bad_settings_on_the_command_line_are_refused(text, match, capsys):
    with pytest.raises(ValueError, match=match):
        benchmark.parse_setting(text)
    assert main(["benchmark", "--out", "unused", "--settings", text]) == 2
    assert "caresser benchmark: error:" in capsys.readouterr().err


def test_help_shows_every_option_with_its_default(capsys):
    with pytest.raises(SystemExit):
        main(["benchmark", "--help"])
    text = " ".join(capsys.readouterr().out.split())
    for option in (
        "--quick",
        "--full",
        "--out",
        "--engine",
        "--workers",
        "--seeds",
        "--settings",
        "--demonstrations",
        "--env-steps",
        "--rl-methods",
        "--tensorboard",
    ):
        assert option in text
    assert "(default local)" in text and "(default 10, --quick 2)" in text


def test_out_defaults_to_runs_benchmark(monkeypatch, capsys):
    from caresser_gym import cli

    assert cli._BENCHMARK_OUT == benchmark.DEFAULT_OUT == "runs/benchmark"
    seen = []

    def stop(out, **kwargs):
        seen.append(out)
        raise ValueError("stopped before any cell")

    monkeypatch.setattr(benchmark, "run_benchmark", stop)
    assert main(["benchmark", "--quick"]) == 2
    assert seen == ["runs/benchmark"]
    with pytest.raises(SystemExit):
        main(["benchmark", "--help"])
    assert "(default runs/benchmark)" in " ".join(capsys.readouterr().out.split())


def test_sb3_learners_without_stable_baselines3_are_refused_in_one_line_before_any_cell(
    tmp_path, monkeypatch, capsys
):
    monkeypatch.setitem(sys.modules, "stable_baselines3", None)  # as if not installed
    out = tmp_path / "bench"
    assert main(["benchmark", "--quick", "--out", str(out), "--workers", "1"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("caresser benchmark: error: the RL learners")
    assert "ppo, a2c, dqn need stable-baselines3 and torch" in err
    assert 'pip install "caresser-gym[rl]"' in err and "--rl-methods q_learning" in err
    assert not out.exists()  # nothing ran, nothing was written
    # Without the SB3 learners the same grid passes the check.
    benchmark.check_extras(benchmark.QUICK.with_options(rl_methods=["q_learning"]))


def test_tensorboard_logs_without_tensorboard_are_refused(monkeypatch):
    monkeypatch.setitem(sys.modules, "tensorboard", None)
    grid = benchmark.QUICK.with_options(tensorboard="logs")
    if importlib.util.find_spec("stable_baselines3") is None:
        pytest.skip("stable-baselines3 is not installed: its check comes first")
    with pytest.raises(ValueError, match="--tensorboard needs the tensorboard package"):
        benchmark.check_extras(grid)
    benchmark.check_extras(grid.with_options(rl_methods=["q_learning"]))  # no SB3: no logs


def test_a_folder_that_is_not_a_benchmark_is_refused(tmp_path, capsys):
    (tmp_path / "notes.txt").write_text("mine")
    assert main(["benchmark", "--quick", "--out", str(tmp_path)]) == 2
    assert "is not empty and is not a benchmark folder" in capsys.readouterr().err
    assert main(["benchmark", "--quick", "--full", "--out", str(tmp_path / "x")]) == 2


@pytest.mark.parametrize(
    "marker",
    [
        "mine",
        "{}",
        '{"format": "caresser-benchmark/1"}',
        '{"format": "caresser-benchmark/1", "grid": "g", "spec": "sweep/spec.toml", "extra": 1}',
    ],
)
def test_a_stray_benchmark_json_does_not_make_a_folder_the_benchmarks(tmp_path, marker, capsys):
    (tmp_path / "benchmark.json").write_text(marker)
    (tmp_path / "results.csv").write_text("mine")
    (tmp_path / "plots").mkdir()
    (tmp_path / "plots" / "figure.png").write_text("mine")
    files = {p: p.read_bytes() for p in tmp_path.rglob("*") if p.is_file()}
    for fresh in ([], ["--fresh"]):
        assert main(["benchmark", "--quick", "--out", str(tmp_path), "--quiet", *fresh]) == 2
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and "benchmark" in err and str(tmp_path) in err, err
    assert {p: p.read_bytes() for p in tmp_path.rglob("*") if p.is_file()} == files


def test_an_empty_out_is_refused_not_the_current_directory(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    assert main(["benchmark", "--quick", "--out", "", "--quiet"]) == 2
    assert "--out must name a directory, got ''" in capsys.readouterr().err
    assert list(tmp_path.iterdir()) == []


@pytest.fixture(scope="module")
def tiny_run(tmp_path_factory):
    """``caresser benchmark --quick`` with the quick grid shrunk to TINY: (folder, tb, stdout)."""
    if importlib.util.find_spec("stable_baselines3") is None:
        pytest.skip('stable-baselines3 is not installed (pip install "caresser-gym[rl]")')
    folder = tmp_path_factory.mktemp("bench")
    out, logs = folder / "out", folder / "tb"
    patch = pytest.MonkeyPatch()
    patch.setattr(benchmark, "QUICK", TINY)
    args = ["benchmark", "--quick", "--out", str(out), "--workers", "1", "--quiet"]
    try:
        printed = io.StringIO()
        with contextlib.redirect_stdout(printed):
            code = main([*args, "--tensorboard", str(logs)])
    finally:
        patch.undo()
    assert code == 0
    return out, logs, printed.getvalue()


@pytest.mark.slow
def test_caresser_benchmark_quick_writes_results_summary_plots_and_histories(tiny_run):
    out, logs, printed = tiny_run
    assert f"benchmark -> {out}: 18 cells (18 run now, 0 done before, 0 failed)" in printed
    results = pd.read_csv(out / "results.csv")
    assert set(REQUIRED) <= set(results.columns)
    assert len(results) == 18
    has_reward = results["method"].isin(["mce_irl", "optimal"])
    assert results.loc[has_reward, ["epic", "starc"]].notna().all().all()
    assert results.loc[~has_reward, ["epic", "starc"]].isna().all().all()
    rl = results[results["regime"] == "env-steps"]
    assert (rl["env_steps"] >= 300).all() and (rl["demonstrations"] == 0).all()
    histories = [
        json.loads(line) for line in (out / "irl_histories.jsonl").read_text().splitlines()
    ]
    assert len(histories) == (results["method"] == "mce_irl").sum() == 6
    assert all(len(h["gap"]) == len(h["grad_norm"]) >= 1 for h in histories)
    text = (out / "summary.md").read_text()
    assert text.startswith("# tiny")
    assert "## frozenlake: ground truth env, expert soft-optimal" in text
    assert "| MCE-IRL | demo-model | 3 | 2 |" in text and "| A2C | env-steps | 300 | 2 |" in text
    summary = pd.read_csv(out / "summary.csv")
    assert (summary["n_seeds"] == 2).all()
    plots = ("return_vs_env_steps", "return_vs_demonstrations", "epic", "starc")
    for name in [*plots[:2], *(f"{p}_vs_demonstrations" for p in plots[2:])]:
        assert (out / "plots" / f"{name}.png").read_bytes()[:4] == b"\x89PNG"
    # SB3's TensorBoard logs, one run per A2C cell.
    assert len(list(logs.glob("frozenlake-env-a2c-300-seed*_1/events.out.tfevents.*"))) == 2


@pytest.mark.slow
def test_caresser_benchmark_resumes_a_finished_grid_without_running_a_cell(tiny_run, capsys):
    out, logs, _ = tiny_run
    before = (out / "results.csv").read_bytes()
    patch = pytest.MonkeyPatch()
    patch.setattr(benchmark, "QUICK", TINY)
    try:
        code = main(
            ["benchmark", "--quick", "--out", str(out), "--quiet", "--tensorboard", str(logs)]
        )
    finally:
        patch.undo()
    assert code == 0
    assert "(0 run now, 18 done before, 0 failed)" in capsys.readouterr().out
    assert (out / "results.csv").read_bytes() == before


@pytest.mark.slow
def test_fresh_keeps_a_users_files_in_a_benchmark_folder(tiny_run, tmp_path):
    out, _, _ = tiny_run
    copy = tmp_path / "copy"
    shutil.copytree(out, copy)
    (copy / "notes.txt").write_text("mine")
    shutil.rmtree(copy / "sweep")  # what --fresh would rerun: here nothing is left to run
    patch = pytest.MonkeyPatch()
    patch.setattr(benchmark, "QUICK", TINY.with_options(rl_methods=["q_learning"], seeds=1))
    try:
        # One worker: the eight cells are quick, and each worker pays its imports.
        code = main(
            ["benchmark", "--quick", "--out", str(copy), "--quiet", "--fresh", "--workers", "1"]
        )
    finally:
        patch.undo()
    assert code == 0
    assert (copy / "notes.txt").read_text() == "mine"
    assert len(pd.read_csv(copy / "results.csv")) == 8


@pytest.mark.slow
def test_an_interrupted_benchmark_says_so_in_its_summary(tiny_run, tmp_path):
    out, logs, _ = tiny_run
    spec = parse_spec(benchmark.grid_spec(TINY.with_options(tensorboard=str(logs))))
    benchmark.write_outputs(out, spec, command="caresser benchmark", complete=False)
    assert "(interrupted: rerun the same command to finish)" in (out / "summary.md").read_text()


@pytest.mark.slow
def test_a_folder_of_a_version_without_starc_resumes_and_says_which_rows_lack_it(
    tiny_run, tmp_path
):
    """Rows of an earlier version (no ``starc`` column) stay as they were; the cells that run
    now get the column; the STARC summary of a group mixing both stays empty, and says so.

    The earlier version's folder is a copy of ``tiny_run``'s with the column taken out."""
    finished, logs, _ = tiny_run
    out = tmp_path / "bench"
    shutil.copytree(finished, out)
    grid = TINY.with_options(tensorboard=str(logs))  # tiny_run's grid: the same spec
    # Make it an earlier version's folder: no starc column, and one MCE-IRL cell not yet run.
    sweep = pd.read_csv(out / "sweep" / "results.csv").drop(columns="starc")
    irl_cells = sweep[(sweep["method"] == "mce_irl") & (sweep["regime"] == "exact-model")]
    rerun = int(irl_cells["cell_id"].iloc[0])
    sweep[sweep["cell_id"] != rerun].to_csv(out / "sweep" / "results.csv", index=False)
    # An earlier version wrote no row digests either (timings.csv without row_sha256).
    timings = pd.read_csv(out / "sweep" / "timings.csv").drop(columns="row_sha256")
    timings[timings["cell_id"] != rerun].to_csv(out / "sweep" / "timings.csv", index=False)
    (out / "plots" / "performance_profile.png").unlink()  # drawn again from the new rows
    again = benchmark.run_benchmark(out, grid=grid, workers=1, progress=False)
    assert again.ran == 1 and again.skipped == 17 and again.failed == 0
    results = pd.read_csv(out / "results.csv")
    has_starc = results["starc"].notna()
    assert has_starc.sum() == 1 and results.loc[has_starc, "method"].item() == "mce_irl"
    summary = pd.read_csv(out / "summary.csv").set_index(["method", "regime"])
    assert (
        summary.loc[("mce_irl", "exact-model"), "starc_mean"]
        != summary.loc[("mce_irl", "exact-model"), "starc_mean"]
    )  # NaN: one of its two seeds has no STARC
    assert summary.loc[("mce_irl", "exact-model"), "epic_mean"] > 0
    text = (out / "summary.md").read_text()
    assert "7 rows with a learnt reward were written by a version without the STARC" in text
    # rliable's aggregates close the summary (over the one setting here, 2 seeds).
    assert "## Aggregate over settings (rliable)" in text
    assert "| MCE-IRL explored-model | Q-learning env-steps | 300 | 1 |" in text
    assert (out / "plots" / "performance_profile.png").read_bytes()[:4] == b"\x89PNG"
