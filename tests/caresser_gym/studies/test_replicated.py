"""Tests of ``caresser study`` (caresser_gym.studies.replicated): the replicated study on the sweep
runner gives the same tables with one or two workers, resumes, writes a study.json that
validates against its schema, and runs end to end from the command line."""

from __future__ import annotations

import dataclasses
import json
import math
import shutil
import sys
from importlib import resources
from pathlib import Path

import jsonschema
import numpy as np
import pandas as pd
import pytest
from budgets import TINY
from scipy import stats as st

from caresser_gym.cli import main
from caresser_gym.loop.caresser import CaresserConfig
from caresser_gym.patients.virtual import STUDY_SIZE
from caresser_gym.studies.replicated import (
    DEFAULT_REPLICATIONS,
    QUICK_REPLICATIONS,
    STARTUP_SECONDS,
    THERAPIST_PHASE_SECONDS,
    VARIANT_CPU_SECONDS,
    adopt_earlier_study,
    expected_seconds,
    retest_study,
    run_replicated_study,
    study_spec,
)
from caresser_gym.studies.replication import retest
from caresser_gym.sweep import run_sweep

SIZE = {"mci": 1, "mild_dementia": 1}
FIGURES = [
    "fig8_ratings.png",
    "fig9a_performance.png",
    "fig9b_levels.png",
    "fig11_sd.png",
    "fig12_action_match.png",
]


def schema() -> dict:
    text = resources.files("caresser_gym").joinpath("data/study.schema.json").read_text()
    return json.loads(text)


def tiny_study(out, workers: int, plots: bool = False, fresh: bool = False):
    return run_replicated_study(
        out,
        replications=2,
        world="paper",
        variants=["caresser", "frozen"],
        size=SIZE,
        config=TINY,
        workers=workers,
        progress=False,
        plots=plots,
        fresh=fresh,
    )


TINY_BUDGETS = dataclasses.replace(CaresserConfig(), goal=TINY.goal, learning=TINY.learning)
"""The default loop (the paper's six sessions, whose hypotheses the quick study's summary
reports) at ``TINY``'s GOAL and MCE-IRL budgets: the programs ``two_workers`` compiled."""


def shrink_the_command(monkeypatch, **settings) -> None:
    """``caresser study`` in this process runs :func:`run_replicated_study` with ``settings``
    (a cohort ``size``, a loop ``config``) over the command's own: the command line gives
    neither, and its defaults cost more than what a test of the command looks at."""
    from functools import partial

    from caresser_gym.studies import replicated

    monkeypatch.setattr(
        replicated, "run_replicated_study", partial(replicated.run_replicated_study, **settings)
    )


@pytest.fixture(scope="module")
def two_workers(tmp_path_factory):
    out = tmp_path_factory.mktemp("study") / "two"
    return out, tiny_study(out, workers=2, plots=True)


@pytest.fixture(scope="module")
def one_worker(two_workers, tmp_path_factory):
    """The same study run again from scratch on one worker, with ``--fresh`` over a copy of
    ``two_workers``' folder that a user has added a file to: (folder, report)."""
    copy = tmp_path_factory.mktemp("study") / "one"
    shutil.copytree(two_workers[0], copy)
    (copy / "notes.txt").write_text("mine")
    return copy, tiny_study(copy, workers=1, fresh=True)


@pytest.mark.slow
def test_one_or_two_workers_give_the_same_tables(two_workers, one_worker):
    out, report = two_workers
    one_out, one_report = one_worker
    assert (one_report.ran, one_report.skipped) == (2, 0)  # run again, not resumed
    for name in ("sweep/results.csv", "sessions.csv", "therapist.csv"):
        assert (one_out / name).read_bytes() == (out / name).read_bytes(), name
    with np.load(out / "policies.npz") as a, np.load(one_out / "policies.npz") as b:
        assert a.files == b.files
        for name in a.files:
            np.testing.assert_array_equal(a[name], b[name])
    one = json.loads((one_out / "study.json").read_text())
    assert one["measures"] == report.study["measures"]
    assert one["hypotheses"] == report.study["hypotheses"]


@pytest.mark.slow
def test_a_study_writes_study_json_the_tables_and_the_figures(two_workers):
    out, report = two_workers
    study = json.loads((out / "study.json").read_text())
    jsonschema.validate(study, schema())
    assert study == report.study
    assert study["replications"] == 2 and study["world"] == "paper"
    assert study["patients"] == SIZE and set(study["variants"]) == {"caresser", "frozen"}
    assert study["config"]["sessions"] == 3 and study["timing"]["workers"] == 2
    sessions = pd.read_csv(out / "sessions.csv")
    assert len(sessions) == 2 * 2 * 2 * 3  # replications x variants x patients x sessions
    assert list(sessions.columns[:3]) == ["replication", "variant", "patient"]
    assert len(pd.read_csv(out / "therapist.csv")) == 2 * 2 * 6
    with np.load(out / "policies.npz") as policies:
        assert policies["caresser_levels"].shape == (2, 2, 3, 61)
        assert policies["therapist_levels"].shape == (2, 2, 6, 61)
    # the study's measure is the mean over replications of each replication's own
    per_replication = sessions[sessions["variant"] == "frozen"].groupby("replication")["rating"]
    assert study["variants"]["frozen"]["measures"]["rating_S1"]["mean"] == pytest.approx(
        sessions[(sessions["variant"] == "frozen") & (sessions["session"] == 1)]
        .groupby("replication")["rating"]
        .mean()
        .mean()
    )
    assert per_replication.ngroups == 2
    for name in FIGURES:
        assert (out / "figures" / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n", name


@pytest.mark.slow
def test_a_finished_study_reruns_without_running_a_replication(two_workers):
    out, report = two_workers
    again = tiny_study(out, workers=2)
    assert (again.ran, again.skipped) == (0, 2)
    assert again.study["measures"] == report.study["measures"]


def test_a_study_needs_two_replications_and_known_variants(tmp_path):
    with pytest.raises(ValueError, match="replications must be an int >= 2"):
        study_spec(1, world="paper", variants=["frozen"], size=SIZE, config=TINY)
    with pytest.raises(ValueError, match=r"unknown variant\(s\) \['nope'\]"):
        study_spec(2, world="paper", variants=["nope"], size=SIZE, config=TINY)
    with pytest.raises(
        ValueError,
        match="unknown world 'moon'; known: \\['calibrated', 'calibrated-attempt-rule', ",
    ):
        run_replicated_study(tmp_path, replications=2, world="moon")


def test_the_command_refuses_bad_settings_in_one_line(tmp_path, capsys):
    assert main(["study", "--replications", "1", "--out", str(tmp_path / "s")]) == 2
    err = capsys.readouterr().err.splitlines()
    assert err == [
        "caresser study: error: replications must be an int >= 2 (a confidence "
        "interval needs two), got 1"
    ]
    assert main(["study", "--variants", "caresser,nope", "--out", str(tmp_path / "s")]) == 2
    assert "unknown variant(s) ['nope']" in capsys.readouterr().err


def test_help_shows_every_option_with_its_default(capsys):
    with pytest.raises(SystemExit):
        main(["study", "--help"])
    text = " ".join(capsys.readouterr().out.split())
    for option in ("--replications", "--quick", "--world", "--variants", "--engine", "--workers"):
        assert option in text
    assert (
        "(default 20; --quick: 3)" in text
        and "(default: paper)" in text
        and "(default local)" in text
    )


@pytest.mark.slow
def test_the_quick_study_runs_end_to_end_from_the_command_line(tmp_path, monkeypatch, capsys):
    # The command in this process (its replications run in the sweep's workers, processes of
    # their own): a second Python process here would only import the package and JAX again.
    # One worker: a second would import the package and compile the programs again (that
    # the worker count leaves the tables as they are is test_one_or_two_workers_...'s). The
    # default sessions at TINY's GOAL and MCE-IRL budgets: the programs the study fixture
    # above compiled, where the default budgets' shapes would compile afresh.
    shrink_the_command(monkeypatch, config=TINY_BUDGETS)
    out = tmp_path / "quick"
    args = ["study", "--quick", "--replications", "2", "--out", str(out), "--quiet"]
    assert main([*args, "--workers", "1"]) == 0
    stdout = capsys.readouterr().out
    assert "caresser study: 2 replications" in stdout
    assert "H5: significant in the paper's direction in" in stdout
    study = json.loads((out / "study.json").read_text())
    jsonschema.validate(study, schema())
    assert study["quick"] and study["patients"] == {"mci": 4, "mild_dementia": 4}
    assert set(study["variants"]) == {"caresser", "frozen", "literal", "dirichlet"}
    assert sorted(p.name for p in (out / "figures").iterdir()) == sorted(FIGURES)


@pytest.mark.slow
def test_the_table_option_prints_the_study_beside_the_paper_without_running(two_workers, capsys):
    out, report = two_workers
    before = (out / "study.json").read_bytes()
    assert main(["study", "--out", str(out), "--table"]) == 0
    text = capsys.readouterr().out
    assert text.startswith("2 replications of 1 MCI + 1 mild-dementia patients, paper world")
    assert "| measure | paper | caresser | frozen |" in text
    sd = report.study["variants"]["frozen"]["measures"]["robot_sd"]
    assert "| robot_sd | 1.73 | " in text and f"{sd['mean']:.3f} [{sd['ci_low']:.3f}" in text
    assert "| H5 |" in text
    assert (out / "study.json").read_bytes() == before


def test_the_table_option_names_a_missing_study_or_variant(tmp_path, capsys):
    assert main(["study", "--out", str(tmp_path), "--table"]) == 2
    assert capsys.readouterr().err == f"caresser study: error: no study.json in {tmp_path}\n"
    shutil.copy(DOCS_STUDY / "study.json", tmp_path / "study.json")
    assert main(["study", "--out", str(tmp_path), "--table", "--variants", "nope"]) == 2
    assert "variants ['nope'] are not in" in capsys.readouterr().err


@pytest.mark.parametrize(
    "edit",
    [
        lambda study: {},
        lambda study: [],
        lambda study: {k: v for k, v in study.items() if k != "patients"},
        lambda study: study | {"variants": {name: 1 for name in study["variants"]}},
        lambda study: study | {"replications": "20"},
        lambda study: study | {"measures": {"robot_sd": {"mean": "x"}}},
    ],
)
def test_the_table_option_on_a_malformed_study_json_is_a_one_line_error(tmp_path, edit, capsys):
    study = json.loads((DOCS_STUDY / "study.json").read_text())
    (tmp_path / "study.json").write_text(json.dumps(edit(study)))
    assert main(["study", "--out", str(tmp_path), "--table"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "study file" in err and "study.json" in err, err


def test_the_table_option_prints_the_committed_study(capsys):
    assert main(["study", "--out", str(DOCS_STUDY), "--table"]) == 0
    assert "| measure | paper | caresser |" in capsys.readouterr().out


@pytest.mark.slow
def test_a_moved_study_resumes_where_it_is(two_workers, tmp_path):
    out, report = two_workers
    moved = tmp_path / "elsewhere"
    shutil.copytree(out, moved)
    again = tiny_study(moved, workers=1)
    assert (again.ran, again.skipped) == (0, 2)
    assert again.study["measures"] == report.study["measures"]
    assert "tables" not in json.dumps(report.study)  # no path in the study either
    assert (moved / "sessions.csv").read_bytes() == (out / "sessions.csv").read_bytes()


@pytest.mark.slow
def test_fresh_deletes_only_what_the_study_wrote(one_worker):
    copy, again = one_worker  # --fresh over a copy of a finished study, plus a user's file
    assert (again.ran, again.skipped) == (2, 0)
    assert (copy / "notes.txt").read_text() == "mine"
    assert not (copy / "figures").exists()  # the earlier study's figures went with it


@pytest.mark.parametrize("name", ["sessions.csv", "study.json", "replications"])
def test_a_folder_with_a_users_files_is_never_written(tmp_path, name, capsys):
    folder = tmp_path / "d"
    folder.mkdir()
    (folder / "sessions.csv").write_text("mine")
    if name == "replications":
        (folder / name).mkdir()
    elif name != "sessions.csv":
        (folder / name).write_text("{}")
    before = sorted((p.name, p.is_file() and p.read_bytes()) for p in folder.iterdir())
    for fresh in ([], ["--fresh"]):
        args = ["study", "--out", str(folder), "--replications", "2", "--quick", *fresh]
        assert main([*args, "--variants", "frozen", "--quiet"]) == 2
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and "study directory" in err, err
    assert sorted((p.name, p.is_file() and p.read_bytes()) for p in folder.iterdir()) == before


def test_an_empty_out_is_refused_not_the_current_directory(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    assert main(["study", "--out", "", "--replications", "2", "--quick", "--quiet"]) == 2
    assert capsys.readouterr().err == (
        "caresser study: error: --out must name a directory, got ''\n"
    )
    assert list(tmp_path.iterdir()) == []


DOCS_STUDY = Path(__file__).resolve().parents[3] / "docs" / "study"


def docs_study_spec():
    """The spec of docs/study (its study.json's command)."""
    variants = ["caresser", "frozen", "literal", "dirichlet", "hybrid"]
    return study_spec(
        20, world="paper", variants=variants, size=STUDY_SIZE, config=CaresserConfig()
    )


def test_the_committed_study_is_taken_over_once_and_its_sweep_resumes(tmp_path):
    copy = tmp_path / "study"
    shutil.copytree(DOCS_STUDY, copy)
    spec = docs_study_spec()
    # Recorded by an earlier version: an absolute path in its spec, no marker.
    assert "/replications" in (copy / "sweep" / "sweep.json").read_text()
    assert adopt_earlier_study(copy, spec)
    assert json.loads((copy / "study-folder.json").read_text()) == {"format": "caresser-study/1"}
    assert not adopt_earlier_study(copy, spec)  # once
    assert '"tables": "replications"' in (copy / "sweep" / "sweep.json").read_text()
    report = run_sweep(spec, copy / "sweep", progress=False)
    assert (report.ran, report.skipped) == (0, 20)
    for name in ("results.csv", "timings.csv", "summary.csv", "summary.md"):
        assert (copy / "sweep" / name).read_bytes() == (DOCS_STUDY / "sweep" / name).read_bytes()


def test_the_committed_study_without_its_raw_tables_says_so(tmp_path):
    copy = tmp_path / "study"
    shutil.copytree(DOCS_STUDY, copy)
    spec = docs_study_spec()
    variants = ["caresser", "frozen", "literal", "dirichlet", "hybrid"]
    with pytest.raises(ValueError, match=r"raw tables of replication\(s\) \[0, 1, 2"):
        run_replicated_study(copy, replications=20, variants=variants, progress=False, plots=False)
    assert (copy / "study.json").read_bytes() == (DOCS_STUDY / "study.json").read_bytes()
    assert spec.sha256() in (copy / "sweep" / "sweep.json").read_text()


def test_another_studys_settings_in_an_earlier_folder_are_not_taken_over(tmp_path):
    copy = tmp_path / "study"
    shutil.copytree(DOCS_STUDY, copy)
    other = study_spec(
        20, world="paper", variants=["caresser"], size=STUDY_SIZE, config=CaresserConfig()
    )
    assert not adopt_earlier_study(copy, other)
    assert not (copy / "study-folder.json").exists()
    with pytest.raises(ValueError, match="is not empty and is not a study directory"):
        run_replicated_study(copy, replications=20, variants=["caresser"], progress=False)


COMMITTED = Path(__file__).resolve().parents[3] / "docs" / "study"


def _tost_by_hand(a: np.ndarray, b: np.ndarray, margin: float = 1.0) -> float:
    """The paired TOST's p-value from its formula: the larger of the two one-sided t-tests of
    the mean difference against -margin and +margin."""
    d = a - b
    se = d.std(ddof=1) / math.sqrt(d.size)
    return max(
        st.t.sf((d.mean() + margin) / se, d.size - 1),
        st.t.cdf((d.mean() - margin) / se, d.size - 1),
    )


def test_the_committed_study_s_tests_follow_from_its_tables():
    study = json.loads((COMMITTED / "study.json").read_text())
    jsonschema.validate(study, schema())
    therapist = pd.read_csv(COMMITTED / "therapist.csv")
    sessions = pd.read_csv(COMMITTED / "sessions.csv")
    again = retest(study, therapist, sessions)
    again["tests_recomputed"]["command"] = study["tests_recomputed"]["command"]
    assert again == study
    # H4's paired equivalence, replication by replication, from the formula
    for variant in ("caresser", "frozen", "hybrid"):
        played = sessions[sessions["variant"] == variant]
        per_patient = played.groupby(["replication", "patient"])[["goal_mean", "attempts"]].mean()
        equivalent = [
            _tost_by_hand(group["goal_mean"].to_numpy(), group["attempts"].to_numpy()) < 0.05
            for _, group in per_patient.groupby(level="replication")
        ]
        h4 = study["variants"][variant]["hypotheses"]["H4"]
        assert h4["fraction_equivalent"] == pytest.approx(np.mean(equivalent)), variant


def test_the_retest_option_rewrites_the_tests_from_the_tables_and_names_what_is_missing(
    tmp_path, capsys
):
    folder = tmp_path / "study"
    shutil.copytree(COMMITTED, folder, ignore=shutil.ignore_patterns("figures", "sweep"))
    study = json.loads((folder / "study.json").read_text())
    for entry in study["variants"].values():  # as an earlier version wrote it
        entry["hypotheses"]["H4"].pop("fraction_equivalent")
    (folder / "study.json").write_text(json.dumps(study))
    assert main(["study", "--out", str(folder), "--retest"]) == 0
    out = capsys.readouterr().out
    assert "| H4 | paired TOST: equivalent within 1 attempt(s) | - | 0.70 |" in out
    rewritten = json.loads((folder / "study.json").read_text())
    assert rewritten["hypotheses"]["H4"]["fraction_equivalent"] == 0.7
    assert rewritten["tests_recomputed"]["command"].endswith("--retest")
    sessions = pd.read_csv(folder / "sessions.csv").drop(columns="goal_mean")
    sessions.to_csv(folder / "sessions.csv", index=False)
    with pytest.raises(
        ValueError, match=r"sessions table '.*sessions.csv' lacks the column\(s\) \['goal_mean'\]"
    ):
        retest_study(folder)
    (folder / "therapist.csv").unlink()
    with pytest.raises(ValueError, match=r"therapist table '.*therapist.csv'"):
        retest_study(folder)
    assert json.loads((folder / "study.json").read_text()) == rewritten  # untouched


RULES_WORLD = '''
"""A world defined outside caresser_gym: the paper world's patients, with a therapist who
always wants the rules reminder (lev_2), demonstrates it 4 times in 5 and rates against it."""

import numpy as np

from caresser_gym.patients.world import Ratings, WorldConfig, make_cohort
from caresser_gym.records.logs import session_log


class RulesReminderTherapist:
    def __init__(self, person):
        self._person = person

    def __getattr__(self, name):  # the patient, the questionnaire, the layout: the paper's
        return getattr(self._person, name)

    def preference(self, phase, session):
        levels = np.full(self.layout.n_states, 2)
        levels[self.layout.terminal] = 0
        return levels

    def therapist_session(self, session, rng):
        policy = np.full((self.layout.n_states, self.n_levels), 0.2 / (self.n_levels - 1))
        policy[:, 2] = 0.8
        return self._person.play("therapist", session, policy, rng)

    def rate(self, phase, session, log, rng):
        moves = session_log(log)
        ratings = np.clip(5.0 - np.abs(moves.tab - 2), 1.0, 5.0)
        return Ratings(ratings, np.full(ratings.shape, 2))


def people(seed, n_mci, n_mild_dementia):
    cohort = make_cohort(WorldConfig(), seed, n_mci, n_mild_dementia)
    return [RulesReminderTherapist(person) for person in cohort]
'''


@pytest.mark.slow
def test_a_study_runs_in_a_world_defined_in_a_file_outside_the_package(
    tmp_path, monkeypatch, request, capsys
):
    (tmp_path / "rules_world.py").write_text(RULES_WORLD)
    # On the path of this process and so of the sweep's worker (a spawned process starts
    # with its parent's sys.path), as PYTHONPATH puts it on a user's.
    monkeypatch.syspath_prepend(str(tmp_path))
    request.addfinalizer(lambda: sys.modules.pop("rules_world", None))  # forgotten afterwards
    # The smallest cohort at TINY's budgets and three sessions (--quick's own: 4 + 4 patients
    # at the default budgets, six sessions): the world's sheet and preference show in every
    # session of every patient, and the summary shows the last session's measures.
    shrink_the_command(monkeypatch, size=SIZE, config=TINY)
    out = tmp_path / "study"
    args = [
        "study", "--world", "rules_world:people", "--quick", "--replications", "2",
        "--variants", "frozen", "--out", str(out), "--quiet", "--no-plots", "--workers", "1",
    ]  # fmt: skip
    assert main(args) == 0
    summary = capsys.readouterr().out
    assert "rating_S3" in summary and "agreement_S3" in summary and "_S6" not in summary
    study = json.loads((out / "study.json").read_text())
    jsonschema.validate(study, schema())
    assert study["world"] == "rules_world:people"
    assert study["world_config"] == {"factory": "rules_world:people"}
    assert "defined outside the package" in study["not_simulated"]["time_of_day"]
    sessions = pd.read_csv(out / "sessions.csv")
    counts = sessions[[f"lev_{level}" for level in range(7)]].to_numpy()
    scores = np.clip(5 - np.abs(np.arange(7) - 2), 1, 5)
    np.testing.assert_allclose(sessions["rating"], counts @ scores / counts.sum(1))  # its sheet
    therapist = pd.read_csv(out / "therapist.csv")
    lev_2 = therapist["lev_2"] / therapist[[f"lev_{level}" for level in range(7)]].sum(axis=1)
    np.testing.assert_allclose(therapist["demo_agreement"], lev_2)  # its preference


def test_a_world_that_does_not_fit_the_protocol_is_refused_naming_it(tmp_path, monkeypatch):
    from caresser_gym.patients.world import cohort_of, world_factory

    (tmp_path / "bad_worlds.py").write_text(
        "def one(seed, a, b):\n    return [object()]\n"
        "def objects(seed, a, b):\n    return [object(), object()]\n"
        "def fails(seed, a, b):\n    raise RuntimeError('no people today')\n"
        "value = 3\n"
    )
    monkeypatch.syspath_prepend(str(tmp_path))
    cases = [
        ("bad_worlds:one", "gave 1 people; a study needs >= 2"),
        ("bad_worlds:objects", r"person 0 \(object\) lacks \['index'"),
        ("bad_worlds:fails", "failed: RuntimeError: no people today"),
        ("bad_worlds:value", "bad_worlds has no callable 'value'"),
        ("no_such_module_here:people", "module 'no_such_module_here' does not import"),
        (":people", "a known name or MODULE:FACTORY"),
    ]
    for world, message in cases:
        with pytest.raises(ValueError, match=message):
            cohort_of(world, 0, 1, 1)
    with pytest.raises(ValueError, match="unknown world 'mars'"):
        world_factory("mars")
    with pytest.raises(ValueError, match="does not import"):
        run_replicated_study(tmp_path / "s", replications=2, world="no_such_module_here:people")
    assert not (tmp_path / "s").exists()


def test_the_command_names_an_unknown_world(tmp_path, capsys):
    with pytest.raises(SystemExit):
        main(["study", "--world", "mars", "--out", str(tmp_path / "s")])
    assert (
        "unknown world 'mars': one of calibrated, calibrated-attempt-rule,"
        in capsys.readouterr().err
    )


def test_the_compare_option_prints_every_variant_in_every_world(capsys):
    from caresser_gym.studies.replication import WORLD_MEASURES, world_table

    folders = [COMMITTED, COMMITTED / "probes" / "paper-sheets"]
    studies = [json.loads((folder / "study.json").read_text()) for folder in folders]
    table = world_table(studies)
    assert list(table.columns) == ["world", "n", "variant", *WORLD_MEASURES]
    assert len(table) == sum(len(s["variants"]) for s in studies)
    hybrid = table[(table["world"] == "paper") & (table["variant"] == "hybrid")].iloc[0]
    paired = studies[0]["variants"]["hybrid"]["difference_from_frozen"]["agreement_change"]
    assert f"; Δ {paired['mean']:+.3f} [{paired['ci_low']:+.3f}" in hybrid["agreement_change"]
    frozen = table[(table["world"] == "paper") & (table["variant"] == "frozen")].iloc[0]
    assert "Δ" not in frozen["robot_sd"]
    assert main(["study", "--compare", *map(str, folders)]) == 0
    out = capsys.readouterr().out
    assert out.startswith("Every variant in every world") and "| paper-sheets | 3 | hybrid |" in out
    with pytest.raises(ValueError, match="no measure 'colour'"):
        world_table(studies, measures=["colour"])


def test_the_expected_time_is_the_rounds_of_the_measured_seconds_per_patient():
    size = {"mci": 10, "mild_dementia": 12}
    frozen, therapist = VARIANT_CPU_SECONDS["frozen"], THERAPIST_PHASE_SECONDS
    # 5 replications on 2 workers: 3 rounds of one replication's 22 patients
    assert expected_seconds(5, ["frozen"], size, 2) == pytest.approx(
        STARTUP_SECONDS + 3 * (therapist + frozen)
    )
    # an unknown variant is costed as the slowest; 8 patients are 8 / 22 of a replication
    slowest = max(VARIANT_CPU_SECONDS.values())
    assert expected_seconds(1, ["mine"], {"mci": 4, "mild_dementia": 4}, 4) == pytest.approx(
        STARTUP_SECONDS + (therapist + slowest) * 8 / 22
    )


def test_a_study_says_its_expected_time_before_it_runs(tmp_path, monkeypatch, capsys):
    class Stop(Exception):
        pass

    def stop(*args, **kwargs):
        raise Stop

    monkeypatch.setattr("caresser_gym.studies.replicated.run_sweep", stop)
    with pytest.raises(Stop):
        run_replicated_study(
            tmp_path / "s", replications=3, quick=True, variants=["frozen"], workers=2
        )
    seconds = expected_seconds(3, ["frozen"], {"mci": 4, "mild_dementia": 4}, 2)
    assert (
        "caresser study: 3 replications x 1 variants of 8 patients on 2 worker(s): expected "
        f"about {seconds:.0f} s"
    ) in capsys.readouterr().err


def test_quick_means_three_replications_unless_they_are_given(tmp_path, monkeypatch):
    calls = []

    def record(out, **kwargs):
        calls.append(kwargs["replications"])
        raise KeyboardInterrupt  # the CLI's own exit, before any output is read

    monkeypatch.setattr("caresser_gym.studies.replicated.run_replicated_study", record)
    for args, replications in (
        (["--quick"], QUICK_REPLICATIONS),
        (["--quick", "--replications", "5"], 5),
        ([], DEFAULT_REPLICATIONS),
    ):
        assert main(["study", "--out", str(tmp_path / "s"), *args]) == 130
        assert calls.pop() == replications
    assert QUICK_REPLICATIONS == 3 and DEFAULT_REPLICATIONS == 20
