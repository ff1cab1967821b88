"""The ``caresser`` command: argument parsing only; the work is in the library.

Commands:
  run       the main job: offline phase + robot sessions for one patient (default: bundled)
  update    fold a real session's log into a run directory
  cohort    the 22-patient study in simulation, with the paper's measures next to ours
  simulate  GOAL episodes for a patient, to a CSV file (session-log schema)
  learn     MCE-IRL + value iteration from an episodes or session-log CSV, to reward and policy
  sweep     a grid of study replications or benchmark cells, on a process pool or Ray
  study     the study replicated N times with counterfactual variants: study.json, tables, figures
  benchmark the IRL-versus-RL benchmark (task suite x regimes x methods), its table and plots
  app       the session app: questionnaire, therapist and robot sessions in a browser
  questionnaire  a questionnaire started from a persona and edited (--set), to a file
  persona-study  what a persona saves in the virtual study: answers changed, offline policy

Errors. :func:`main` is the one place where errors become what the user sees: a bad input or
setting (a ``ValueError``) prints one line ``caresser COMMAND: error: ...`` naming the file or
the flag and exits 2, as argparse does for a bad option; an operating-system error (a path that
cannot be written, a directory locked by another run) prints one line and exits 1; Ctrl-C exits
130 (saying so, and that rerunning resumes where the command resumes). Settings are parsed as
ASCII numbers (finite floats, integers; every integer option with an upper bound,
:data:`INTEGER_BOUNDS`, said in its help) here and checked for their range where they are used
(the configs of :mod:`caresser_gym.loop`, :mod:`caresser_gym.sim`, :mod:`caresser_gym.learning`,
through :mod:`caresser_gym._checks`); a range error names the flag.
"""

from __future__ import annotations

import argparse
import gc
import math
import re
import shlex
import sys
import time
import warnings
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import NoReturn

import numpy as np

from caresser_gym._checks import check_number, finite_decimal
from caresser_gym.records.lock import LockHeld

SUMMARY_COLUMNS = [
    "phase",
    "session",
    "policy",
    "attempts",
    "mistakes",
    "timeouts",
    "tokens_by_therapist",
    "mean_level",
    "rating",
    "goal_mean_attempts",
    "policy_match_therapist",
    "model_distance_to_truth",
    "tracker_mode",
]

FIELD_FLAGS = {"max_iterations": "--irl-iterations", "n_episodes": "--episodes"}
"""Settings whose flag is not ``--`` + the setting's name with dashes."""

RESUMABLE = ("run", "cohort", "sweep", "study")
"""Commands that a rerun resumes after an interruption."""


# --- parsing -------------------------------------------------------------------------------


class _Parser(argparse.ArgumentParser):
    """argparse with one-line errors (the usage is one ``--help`` away)."""

    def error(self, message: str) -> None:  # type: ignore[override]
        self.exit(2, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


class _Help(argparse.HelpFormatter):
    """Every option's help ends with its default, unless the help already says it, and an
    integer option's with its bound."""

    def _get_help_string(self, action: argparse.Action) -> str:
        text = self._with_default(action)
        if isinstance(action.type, _AtMost):
            text = f"{text} (at most {action.type.maximum})"
        return text

    @staticmethod
    def _with_default(action: argparse.Action) -> str:
        text = action.help or ""
        default = action.default
        if action.required:
            return f"{text} (required)"
        if (
            "(default" in text
            or default in (None, argparse.SUPPRESS)
            or isinstance(default, bool)
            or not action.option_strings
        ):
            return text
        return f"{text} (default: %(default)s)"


_INTEGER = re.compile(r"-?[0-9]+\Z")


def _integer(text: str) -> int:
    """An integer option: ASCII digits with an optional minus (``int()`` would also take
    ``1_000``, `` 7`` and other scripts' digits)."""
    if not _INTEGER.match(text) or len(text) > 19:
        raise argparse.ArgumentTypeError(f"expected an integer, got {text!r}")
    return int(text)


class _AtMost:
    """An integer option with an upper bound (:func:`_integer`, then ``<= maximum``); the help
    says the bound. The bounds keep a command's memory and time sane: every integer option of
    every command has one (:data:`INTEGER_BOUNDS`)."""

    def __init__(self, maximum: int) -> None:
        self.maximum = maximum
        self.__name__ = f"integer <= {maximum}"  # argparse's name for the type

    def __call__(self, text: str) -> int:
        value = _integer(text)
        if value > self.maximum:
            raise argparse.ArgumentTypeError(f"expected an integer <= {self.maximum}, got {text!r}")
        return value


INTEGER_BOUNDS = {
    "--sessions": 1_000,
    "--epochs": 1_000,
    "--runs": 10_000,
    "--irl-iterations": 1_000_000,
    "--episodes": 1_000_000,
    "--mci": 1_000,
    "--mild-dementia": 1_000,
    "--replications": 10_000,
    "--workers": 1_024,
    "--seeds": 1_000,
    "--demonstrations": 1_000_000,
    "--env-steps": 1_000_000,
}
"""The upper bound of every integer option (``--seed`` and ``--port`` have their own ranges):
a study replication's cohort and sessions as the sweep's kind bounds them
(:data:`caresser_gym.studies.kinds.MAX_PATIENTS`, ``MAX_SESSIONS``), a benchmark cell's budget as
:data:`caresser_gym.baselines.protocol.MAX_BUDGET`, GOAL's epochs x runs and a simulation's
episodes to minutes, a process pool to 1,024 workers, a benchmark to 1,000 seeds (with the
sweep's 100,000 cells, :data:`caresser_gym.sweep.spec.MAX_CELLS`). Before,
``caresser benchmark --seeds 1_000_000_000`` grew to 24 GB and ``--env-steps
99999999999999999999999`` to 12 GB per worker."""


def _bounded(flag: str) -> _AtMost:
    return _AtMost(INTEGER_BOUNDS[flag])


def _seed(text: str) -> int:
    value = _integer(text)
    if value < 0:
        raise argparse.ArgumentTypeError(f"a seed must be an integer >= 0, got {text!r}")
    return value


def _port(text: str) -> int:
    value = _integer(text)
    if not 0 <= value <= 65535:
        raise argparse.ArgumentTypeError(f"a port must be in 0..65535, got {text!r}")
    return value


def _number(text: str) -> float:
    """A real option: an ASCII decimal that is finite (no ``inf``, ``nan``, ``1e999``)."""
    value = finite_decimal(text)
    if math.isnan(value):
        raise argparse.ArgumentTypeError(f"expected a finite number, got {text!r}")
    return value


FIGURE_FORMATS = ("png", "pdf", "svg")
"""caresser_gym.figures.FIGURE_FORMATS, spelt out: the parser does not import the plots."""


def _dpi(text: str) -> int:
    from caresser_gym.figures import FigureOutput

    value = _integer(text)
    try:
        FigureOutput(dpi=value)  # its range, in one place
    except ValueError as err:
        raise argparse.ArgumentTypeError(str(err)) from None
    return value


def add_figure_options(parser: argparse.ArgumentParser) -> None:
    """``--format`` and ``--dpi``: the file format and resolution of a command's figures."""
    parser.add_argument(
        "--format",
        choices=FIGURE_FORMATS,
        default=FIGURE_FORMATS[0],
        help="figures' file format (pdf and svg: vector graphics for a paper)",
    )
    parser.add_argument(
        "--dpi",
        type=_dpi,
        default=100,
        help="figures' dots per inch (PNG pixels; 300 for print)",
    )


def _levels(folder: Path) -> int:
    """The number of assistance levels of the patient whose questionnaire is in ``folder``
    (the run figure's assistance axis spans them)."""
    from caresser_gym.bn.questionnaire import Questionnaire

    return Questionnaire.load(folder / "questionnaire.json").n_levels


def figure_output(args: argparse.Namespace):
    """The :class:`caresser_gym.figures.FigureOutput` of ``--format`` and ``--dpi``."""
    from caresser_gym.figures import FigureOutput

    return FigureOutput(format=args.format, dpi=args.dpi)


def _config(args: argparse.Namespace):
    from caresser_gym.loop.adaptation import AdaptationConfig
    from caresser_gym.loop.caresser import CaresserConfig
    from caresser_gym.sim.goal import GoalConfig, TimingRule

    timing = TimingRule() if getattr(args, "timing", False) else None  # run and app have it
    adapt = getattr(args, "adapt_exercise", False)  # run and app have it
    return CaresserConfig(
        adaptation=AdaptationConfig() if adapt else None,
        goal=GoalConfig(epochs=args.epochs, runs=args.runs, epsilon=args.epsilon, timing=timing),
        learning=_learning_config(args),
        update=args.update,
        alpha=args.alpha,
        threshold=args.threshold,
        therapist_update=args.therapist_update,
        validation=args.validation,
        sessions=args.sessions,
    )


THERAPIST_UPDATES = {
    "robot-log": "the robot's log (Alg. 3)",
    "none": "nothing",
    "corrections": "the therapist's corrections on the report sheet",
}
"""The therapist network's update rules (``CaresserConfig.therapist_update``), described."""


def _or(items: Iterable[str]) -> str:
    """'a, b, or c'; 'a or b'; 'a'."""
    *first, last = list(items)
    if not first:
        return last
    return f"{', '.join(first)}{',' if len(first) > 1 else ''} or {last}"


def _add_loop_options(parser: argparse.ArgumentParser) -> None:
    """The options of :func:`_config`, their defaults those of :class:`CaresserConfig`."""
    from caresser_gym.loop.caresser import CHOICES, CaresserConfig

    loop = CaresserConfig()
    parser.add_argument("--no-plots", action="store_true", help="skip the plots")
    parser.add_argument("--quiet", action="store_true", help="no progress bar")
    group = parser.add_argument_group("CARESSER loop")
    group.add_argument(
        "--sessions",
        type=_bounded("--sessions"),
        default=loop.sessions,
        help="robot sessions to play",
    )
    group.add_argument(
        "--epochs", type=_bounded("--epochs"), default=loop.goal.epochs, help="GOAL epochs N"
    )
    group.add_argument(
        "--runs", type=_bounded("--runs"), default=loop.goal.runs, help="GOAL runs per epoch M"
    )
    group.add_argument(
        "--epsilon",
        type=_number,
        default=loop.goal.epsilon,
        help="GOAL's starting reshaping probability",
    )
    group.add_argument(
        "--threshold",
        type=_number,
        default=loop.threshold,
        help="tracker threshold thr, in attempts",
    )
    group.add_argument(
        "--update",
        choices=CHOICES["update"],
        default=loop.update,
        help="network update: Alg. 1 blend, Dirichlet, or frozen (nothing is updated or "
        "relearnt: the offline policy plays every session, the online phase's baseline)",
    )
    group.add_argument("--alpha", type=_number, default=loop.alpha, help="Alg. 1 learning rate")
    group.add_argument(
        "--therapist-update",
        choices=list(THERAPIST_UPDATES),
        default=loop.therapist_update,
        help="what updates the therapist network: " + _or(THERAPIST_UPDATES.values()),
    )
    group.add_argument(
        "--validation",
        choices=CHOICES["validation"],
        default=loop.validation,
        help="the validation loop's criterion: a quarter of GOAL's episodes near m_s (the "
        "paper's), GOAL's mean, or the learnt policy's expected attempts",
    )
    _add_learning_options(group)


def _add_adapt_option(parser: argparse.ArgumentParser, then: str) -> None:
    """``--adapt-exercise`` (read by :func:`_config`): exercise adaptation, issue 28."""
    parser.add_argument(
        "--adapt-exercise",
        action="store_true",
        help="adapt the exercise between robot sessions: when the tracker saturates (lev_0 "
        "and still better than expected, or the most help and still worse) the neighbouring "
        "exercise whose predicted attempts are nearest m_s is proposed; "
        f"{then} (docs/design/exercise-adaptation.md)",
    )


def _add_learning_options(group) -> None:
    """The options of :func:`_learning_config`, their defaults those of
    :class:`LearningConfig`."""
    from caresser_gym.learning.policy import POLICY_FORMS, LearningConfig

    learning = LearningConfig()
    group.add_argument(
        "--discount",
        type=_number,
        default=learning.discount,
        help="gamma; < 1 plans over an infinite horizon (1: the finite horizon 5K)",
    )
    group.add_argument(
        "--policy",
        choices=POLICY_FORMS,
        default=learning.policy,
        help="the robot's policy: greedy (the paper's), Boltzmann over Q, or the MCE soft "
        "policy MCE-IRL fits",
    )
    group.add_argument("--stochastic", action="store_true", help="the same as --policy boltzmann")
    group.add_argument(
        "--temperature",
        type=_number,
        default=learning.temperature,
        help="temperature of the Boltzmann policy",
    )
    group.add_argument(
        "--irl-iterations",
        type=_bounded("--irl-iterations"),
        default=learning.max_iterations,
        help="cap on MCE-IRL iterations",
    )


def _learning_config(args: argparse.Namespace):
    from caresser_gym.learning.policy import LearningConfig

    return LearningConfig(
        infinite=args.discount < 1.0,
        discount=args.discount,
        policy="boltzmann" if args.stochastic else args.policy,
        temperature=args.temperature,
        max_iterations=args.irl_iterations,
    )


def _print_table(frame, columns: list[str]) -> None:
    """A table with two decimals; a cell a row does not have (a therapist session's rating,
    a real session's distance to the truth) prints as ``-``, never NaN."""
    import pandas as pd

    shown = frame[[c for c in columns if c in frame]].copy()
    for column in shown:
        if not pd.api.types.is_float_dtype(shown[column]) and shown[column].isna().any():
            shown[column] = [("-" if pd.isna(v) else v) for v in shown[column]]
    with pd.option_context("display.width", 200, "display.max_columns", 30):
        print(shown.to_string(index=False, na_rep="-", float_format="{:.2f}".format))


def _progress(total: int, desc: str, quiet: bool):
    """A progress bar on stderr (silenced by ``--quiet``)."""
    from tqdm import tqdm

    # Shown after a second: a command that fails on its inputs prints only its error.
    return tqdm(total=total, desc=desc, unit="session", disable=quiet, file=sys.stderr, delay=1)


# --- commands ------------------------------------------------------------------------------


def cmd_run(args: argparse.Namespace) -> int:
    from caresser_gym.patients.profile import default_patient_dir
    from caresser_gym.records.folders import check_folder
    from caresser_gym.records.io import read_json
    from caresser_gym.studies.plots import plot_run
    from caresser_gym.studies.rundir import (
        RUN_DIRECTORY,
        exercise_proposals,
        run_patient_study,
        run_steps,
    )

    check_folder(args.out, RUN_DIRECTORY, fresh=args.fresh, name="--out")
    patient = Path(args.patient) if args.patient else default_patient_dir()
    if not patient.is_dir():
        raise ValueError(
            f"--patient {str(patient)!r} is not a patient folder (questionnaire.json, "
            "therapist_session_*.csv, truth/)"
        )
    out = Path(args.out)
    config = _config(args)
    start = time.perf_counter()
    with _progress(config.sessions + 1, "CARESSER sessions", args.quiet) as bar:
        summary = run_patient_study(
            patient,
            out,
            seed=args.seed,
            config=config,
            resume=not args.fresh,
            overwrite=args.fresh,
            progress=lambda step: bar.update(1),
        )
    plot = (
        None
        if args.no_plots
        else plot_run(
            summary,
            out / "plots" / "run.png",
            n_levels=_levels(out / "patient"),
            output=figure_output(args),
        )
    )
    print(f"CARESSER run for {patient} (seed {args.seed}) -> {out}")
    _print_table(summary, [*SUMMARY_COLUMNS, "exercise"])
    for session, proposal in exercise_proposals(out):
        print(f"exercise after session {session}: {proposal['reason']}")
    steps = run_steps(out)
    timing = read_json(steps[-1] / "learned.json", "learned step").get("goal_timing")
    if timing is not None:  # a timing run: where GOAL's therapist took his waits from
        print(f"GOAL's therapist waited by {timing}")
    print(
        f"done in {time.perf_counter() - start:.1f} s; steps in {out}/{steps[0].name}/"
        + (f" .. {steps[-1].name}/" if len(steps) > 1 else "")
        + ", summary.csv"
        + ("" if plot is None else f", plots/{plot.name}")
    )
    return 0


def cmd_update(args: argparse.Namespace) -> int:
    from caresser_gym.studies.plots import plot_run
    from caresser_gym.studies.rundir import update_run

    start = time.perf_counter()
    result = update_run(args.run_dir, args.log, ratings=args.ratings)
    if not args.no_plots:
        run = Path(args.run_dir)
        plot_run(
            result.summary,
            run / "plots" / "run.png",
            n_levels=_levels(run / "patient"),
            output=figure_output(args),
        )
    _print_table(result.summary.tail(1), SUMMARY_COLUMNS)
    print(
        f"session {int(result.summary['session'].iloc[-1])} folded in "
        f"({time.perf_counter() - start:.1f} s) -> {result.step}/; the next session's policy: "
        f"{result.step / 'policy.json'}"
    )
    return 0


def cmd_cohort(args: argparse.Namespace) -> int:
    from caresser_gym.records.folders import check_folder
    from caresser_gym.records.io import markdown_table, write_text_atomic
    from caresser_gym.studies.cohort import COHORT_DIRECTORY, cohort_table, run_cohort
    from caresser_gym.studies.plots import plot_cohort

    check_folder(args.out, COHORT_DIRECTORY, fresh=False, name="--out")
    out = Path(args.out)
    size = {"mci": args.mci, "mild_dementia": args.mild_dementia}
    config = _config(args)
    start = time.perf_counter()
    total = max(args.mci + args.mild_dementia, 0) * (config.sessions + 1)
    with _progress(total, "cohort sessions", args.quiet) as bar:
        results = run_cohort(
            out,
            seed=args.seed,
            config=config,
            size=size,
            progress=lambda name, step: bar.update(1),
        )
    table = cohort_table(results)
    write_text_atomic(out / "cohort_table.md", markdown_table(table))
    if not args.no_plots:
        plot_cohort(results, out / "plots", output=figure_output(args))
    print(f"CARESSER cohort study, {len(results['patients'])} patients (seed {args.seed}) -> {out}")
    _print_table(table, ["measure", "paper", "this run"])
    print(f"done in {time.perf_counter() - start:.1f} s")
    return 0


def cmd_simulate(args: argparse.Namespace) -> int:
    from caresser_gym._checks import check_int
    from caresser_gym.patients.profile import load_profile
    from caresser_gym.records.io import check_output_file
    from caresser_gym.records.logs import write_log
    from caresser_gym.sim.goal import GoalConfig, Tracker, run_goal

    check_output_file(args.out, "--out")
    check_int("episodes", args.episodes)
    profile = load_profile(args.patient, seed=args.seed if args.patient == "random" else None)
    if args.minari:
        from caresser_gym.records.episodes import check_new_minari_id

        try:
            dataset_path = check_new_minari_id(args.minari)  # before any work
        except ImportError as err:
            raise ValueError(f"--minari: {err}") from err
    config = GoalConfig(
        epochs=1,
        runs=args.episodes,
        epsilon=args.epsilon,
        mode=Tracker(args.mode),
        patient_argmax=args.argmax,
    )
    rng = np.random.default_rng(args.seed)
    episodes = run_goal(profile.patient, profile.therapist, config, rng)
    write_log(
        episodes.to_log(rng), args.out, n_levels=profile.n_levels, max_attempts=profile.max_attempts
    )
    print(
        f"{episodes.n_episodes} GOAL episodes ({args.mode}) for {profile.name} -> {args.out}: "
        f"mean attempts {episodes.attempts.mean():.2f}, mistakes {episodes.mistakes.mean():.2f}, "
        f"timeouts {episodes.timeouts.mean():.2f}"
    )
    if args.minari:
        from caresser_gym.envs.datasets import to_minari

        seed = args.seed if args.patient == "random" else None
        to_minari(
            episodes,
            args.minari,
            patient=args.patient,
            patient_seed=seed,
            algorithm_name=f"GOAL ({args.mode}, epsilon {args.epsilon})",
        )
        print(f"Minari dataset {args.minari} -> {dataset_path}")
    return 0


def cmd_learn(args: argparse.Namespace) -> int:
    import irl
    from caresser_gym.learning.policy import learn, save_reward
    from caresser_gym.patients.profile import build_mdp, load_profile
    from caresser_gym.records.episodes import Episodes
    from caresser_gym.records.io import check_output_dir, check_output_file

    out = check_output_dir(args.out, "--out")
    for name in ("reward.csv", "policy.json"):
        check_output_file(out / name, "--out")
    config = _learning_config(args)
    profile = load_profile(args.patient, seed=args.seed if args.patient == "random" else None)
    episodes = Episodes.from_log(
        args.episodes, n_levels=profile.n_levels, max_attempts=profile.max_attempts
    )
    with warnings.catch_warnings():
        # Said below in this command's words (irl's warning names irl's arguments).
        warnings.simplefilter("ignore", irl.ConvergenceWarning)
        learned = learn(build_mdp(profile), episodes, config)
    save_reward(learned.reward, out / "reward.csv")
    learned.policy.save(out / "policy.json")
    status = "converged" if learned.converged else "did not converge"
    print(
        f"MCE-IRL on {episodes.n_episodes} episodes ({status} after {learned.iterations} iterations, "
        f"feature gap {learned.feature_gap:.2e}) -> {out}/reward.csv, {out}/policy.json"
    )
    if not learned.converged:
        print(
            f"caresser learn: warning: MCE-IRL did not converge within --irl-iterations "
            f"{args.irl_iterations} (final feature gap {learned.feature_gap:.2e}); the reward and "
            "policy written are the last iterate's. Raise --irl-iterations, or check that the "
            "episodes come from --patient's exercise.",
            file=sys.stderr,
        )
    return 0


def cmd_sweep(args: argparse.Namespace) -> int:
    import pandas as pd

    from caresser_gym.sweep import job_kinds, run_sweep
    from caresser_gym.sweep.engines import WorkerDied

    if args.kinds:
        for kind in job_kinds().values():
            print(f"{kind.name}: {kind.description}")
            for name, p in kind.parameters.items():
                default = "(required)" if p.required else f"= {p.default!r}"
                types = "|".join(t.__name__ for t in p.types)
                print(f"    {name} ({types}) {default}  {p.help}")
        return 0
    if args.spec is None:
        raise ValueError("name a SPEC file (or --kinds to list the job kinds)")
    out = args.out if args.out is not None else str(Path("runs") / "sweeps" / Path(args.spec).stem)
    try:
        report = run_sweep(
            args.spec,
            out,
            engine=args.engine,
            workers=args.workers,
            address=args.address,
            fresh=args.fresh,
            progress=not args.quiet,
        )
    except KeyboardInterrupt:
        print("interrupted; rerun the same command to resume", file=sys.stderr)
        return 130
    except WorkerDied as err:
        print(f"caresser sweep: error: {err}", file=sys.stderr)
        return 1
    print(
        f"sweep {args.spec} -> {out}: {report.cells} cells ({report.ran} run now, "
        f"{report.skipped} done before, {report.failed} failed) in {report.seconds:.1f} s "
        f"on {report.engine} ({report.workers} workers)"
    )
    with pd.option_context(
        "display.width", 200, "display.max_columns", 30, "display.max_rows", 500
    ):
        print(report.summary.to_string(index=False, float_format="{:.4g}".format))
    print(f"results: {out}/results.csv; summary: {out}/summary.csv, {out}/summary.md")
    if report.failed:
        print(
            f"{report.failed} cells failed (errors in results.csv, tracebacks in {out}/errors/); "
            "rerun the same command to retry them",
            file=sys.stderr,
        )
        return 1
    return 0


def _add_sweep_parser(commands) -> None:
    sweep = commands.add_parser(
        "sweep",
        help="a grid of study replications or benchmark cells, locally or on Ray",
        description="Run every cell (setting x seed) of a TOML spec, each a pure function of its "
        "parameters and seed, on a process pool or Ray; rows go to OUT/results.csv as cells "
        "finish (ordered by cell_id), a rerun resumes, and the end prints the mean and 95% CI "
        "per group (OUT/summary.csv, summary.md). Specs: examples/sweeps/.",
    )
    sweep.add_argument("spec", nargs="?", metavar="SPEC", help="the sweep's TOML spec")
    sweep.add_argument(
        "--out", default=None, help="sweep directory (default runs/sweeps/<SPEC name>)"
    )
    sweep.add_argument(
        "--engine",
        choices=["local", "ray"],
        default="local",
        help="local process pool, or Ray (the 'distributed' extra) (default local)",
    )
    sweep.add_argument(
        "--workers",
        type=_bounded("--workers"),
        default=None,
        help="worker processes / Ray CPUs (default: the CPUs available; with --address, the "
        "cluster's CPUs)",
    )
    sweep.add_argument(
        "--address",
        default=None,
        help="join this Ray cluster (e.g. 'auto' or HOST:6379, from 'ray start --head') "
        "(default: a local Ray for the sweep)",
    )
    sweep.add_argument(
        "--fresh",
        action="store_true",
        help="discard the results already in OUT (only in a directory caresser sweep created)",
    )
    sweep.add_argument("--quiet", action="store_true", help="no progress bar")
    sweep.add_argument(
        "--kinds", action="store_true", help="list the job kinds and their parameters, and exit"
    )
    sweep.set_defaults(func=cmd_sweep)


def cmd_study(args: argparse.Namespace) -> int:
    from caresser_gym.studies.replicated import (
        DEFAULT_REPLICATIONS,
        QUICK_REPLICATIONS,
        run_replicated_study,
    )
    from caresser_gym.studies.replication import DEFAULT_VARIANTS
    from caresser_gym.sweep.engines import WorkerDied

    if args.retest:
        from caresser_gym.studies.replicated import retest_study

        retest_study(args.out, command=args.command_line)
        print(f"caresser study: tests recomputed from the tables in {args.out}", file=sys.stderr)
        return _print_study_tables(args)
    if args.compare:
        return _print_world_table(args.compare)
    if args.table:
        return _print_study_tables(args)
    start = time.perf_counter()
    variants = (
        [name.strip() for name in args.variants.split(",") if name.strip()]
        if args.variants is not None
        else list(DEFAULT_VARIANTS)
    )
    try:
        report = run_replicated_study(
            args.out,
            replications=args.replications
            or (QUICK_REPLICATIONS if args.quick else DEFAULT_REPLICATIONS),
            world=args.world,
            variants=variants,
            quick=args.quick,
            engine=args.engine,
            workers=args.workers,
            address=args.address,
            fresh=args.fresh,
            progress=not args.quiet,
            plots=not args.no_plots,
            figures=figure_output(args),
            command=args.command_line,
        )
    except KeyboardInterrupt:
        print("interrupted; rerun the same command to resume", file=sys.stderr)
        return 130
    except WorkerDied as err:
        print(f"caresser study: error: {err}", file=sys.stderr)
        return 1
    study = report.study
    print(
        f"caresser study: {study['replications']} replications ({report.ran} run now, "
        f"{report.skipped} done before) in the {study['world']} world -> {args.out}/study.json"
    )
    last = study["config"]["sessions"]  # the paper's sixth by default
    rows = []
    shown = ("robot_sd", "therapist_sd", "rating_S1", f"rating_S{last}", f"agreement_S{last}")
    for name in dict.fromkeys(shown):  # the first and the last session
        m = study["measures"][name]
        rows.append(f"  {name:16s} {m['mean']:.3f} [{m['ci_low']:.3f}, {m['ci_high']:.3f}]")
    print(f"{study['main_variant']} (mean, 95% CI over replications):")
    print("\n".join(rows))
    for name, h in study["hypotheses"].items():
        print(
            f"  {name}: significant in the paper's direction in "
            f"{h['fraction_significant']:.0%} of replications -> reproduced: {h['reproduced']}"
        )
    print(f"done in {time.perf_counter() - start:.1f} s")
    return 0


def _print_study_tables(args: argparse.Namespace) -> int:
    """``caresser study --table``: OUT/study.json's measures and tests as markdown tables."""
    from caresser_gym.records.io import markdown_table, read_json
    from caresser_gym.studies.replication import (
        REPORT_MEASURES,
        TIMING_MEASURES,
        baseline_table,
        hypothesis_table,
        measure_table,
    )

    path = Path(args.out) / "study.json"
    if not path.is_file():
        print(f"caresser study: error: no study.json in {args.out}", file=sys.stderr)
        return 2
    # Checked against its schema: a hand-made or damaged file is a one-line error naming it.
    study = read_json(path, "study", schema="study")
    if args.variants is None:
        variants = list(study["variants"])
    else:
        variants = [name.strip() for name in args.variants.split(",") if name.strip()]
    missing = [name for name in variants if name not in study["variants"]]
    if missing:
        print(
            f"caresser study: error: variants {missing} are not in {path} "
            f"(it holds {list(study['variants'])})",
            file=sys.stderr,
        )
        return 2
    size = study["patients"]
    print(
        f"{study['replications']} replications of {size['mci']} MCI + "
        f"{size['mild_dementia']} mild-dementia patients, {study['world']} world; "
        "mean [95% CI] over replications"
    )
    print()
    print(markdown_table(measure_table([study], REPORT_MEASURES, variants)), end="")
    print()
    print(
        "The paper's tests: the fraction of replications significant in the paper's "
        "direction (H4: not significant), and the verdict"
    )
    print()
    print(markdown_table(hypothesis_table([study], variants)), end="")
    if any("wait_agreement" in study["variants"][v]["measures"] for v in variants):
        print()
        print(
            "When to assist (the therapist waits by TimingRule; a level-only robot offers "
            "now): mean [95% CI] over replications, then each variant paired with its baseline"
        )
        print()
        print(markdown_table(measure_table([study], TIMING_MEASURES, variants)), end="")
        paired = baseline_table([study], TIMING_MEASURES, variants)
        if len(paired):
            print()
            print(markdown_table(paired), end="")
    return 0


def _print_world_table(folders: list[str]) -> int:
    """``caresser study --compare DIR ...``: every variant in every world, from their
    study.json files, as one markdown table."""
    from caresser_gym.records.io import markdown_table, read_json
    from caresser_gym.studies.replication import world_table

    studies = [
        read_json(Path(folder) / "study.json", "study", schema="study") for folder in folders
    ]
    print(
        "Every variant in every world: mean [95% CI] over replications; Δ: the paired "
        "difference from frozen on the same people [95% CI]"
    )
    print()
    print(markdown_table(world_table(studies)), end="")
    return 0


def _world(text: str) -> str:
    """``--world``: a named world, or ``MODULE:FACTORY`` (checked when the study starts, in
    the one place that imports it)."""
    from caresser_gym.patients.world import WORLDS, is_plugin_world

    if text in WORLDS or is_plugin_world(text):
        return text
    raise argparse.ArgumentTypeError(
        f"unknown world {text!r}: one of {', '.join(sorted(WORLDS))}, or MODULE:FACTORY"
    )


def _add_study_parser(commands) -> None:
    from caresser_gym.studies.replication import DEFAULT_VARIANTS, DEFAULT_WORLD, VARIANTS

    study = commands.add_parser(
        "study",
        help="the study replicated N times with counterfactual variants",
        description="Replicate the paper's study in simulation: each replication draws a "
        "cohort of virtual patients (10 MCI + 12 mild dementia; --quick: 4 + 4), their "
        "therapist sessions, then the robot sessions of every variant on the same people. "
        "Writes OUT/study.json (every measure as the mean and 95% CI over replications, the "
        "paper's tests of H1, H3, H4, H5 with the fraction of replications that reproduce "
        "them), sessions.csv, therapist.csv, policies.npz and figures/. Runs on the sweep "
        "runner: resumable, local or Ray. Variants: "
        + "; ".join(f"{v.name}: {v.description}" for v in VARIANTS.values()),
    )
    study.add_argument(
        "--replications",
        type=_bounded("--replications"),
        default=None,
        help="replications, seeds 0..N-1 (default 20; --quick: 3)",
    )
    study.add_argument("--out", default="runs/study", help="study directory (default runs/study)")
    study.add_argument(
        "--quick",
        action="store_true",
        help="a smoke run: a reduced cohort (4 MCI + 4 mild dementia) and, unless "
        "--replications is given, 3 replications; prints its expected time",
    )
    study.add_argument(
        "--world",
        type=_world,
        default=DEFAULT_WORLD,
        help="virtual world: legacy (caresser cohort's), paper (the research design's, where "
        "the paper's mechanisms can matter), paper-nohf (paper without H3's human factors), "
        "paper-sheets (paper with report sheets as Sect. 6.8 describes them: corrections only "
        "where the therapist disagrees, on half of those moves, as noisy as his "
        "demonstrations), paper-table / paper-attempt-rule / paper-inconsistent / "
        "paper-drifting (another therapist of the family, with realistic sheets), calibrated "
        "(paper-sheets fitted to the paper's therapist arm), calibrated-table / "
        "calibrated-attempt-rule / calibrated-inconsistent / calibrated-drifting (each other "
        "therapist fitted the same way), or "
        "MODULE:FACTORY, a world defined outside the package (factory(seed, n_mci, "
        "n_mild_dementia) -> people of the VirtualPerson protocol; the module on PYTHONPATH)",
    )
    study.add_argument(
        "--variants",
        default=None,
        help=f"comma-separated variants (default {','.join(DEFAULT_VARIANTS)}; with --table: "
        f"those in the study; known: {', '.join(VARIANTS)})",
    )
    study.add_argument(
        "--engine",
        choices=["local", "ray"],
        default="local",
        help="local process pool, or Ray (the 'distributed' extra) (default local)",
    )
    study.add_argument(
        "--workers",
        type=_bounded("--workers"),
        default=None,
        help="worker processes / Ray CPUs (default: the CPUs available)",
    )
    study.add_argument(
        "--address", default=None, help="join this Ray cluster (default: a local Ray)"
    )
    study.add_argument(
        "--fresh",
        action="store_true",
        help="discard the replications already in OUT (e.g. after changing the settings)",
    )
    study.add_argument("--no-plots", action="store_true", help="skip the figures")
    add_figure_options(study)
    study.add_argument(
        "--table",
        action="store_true",
        help="run nothing: print OUT/study.json's measures and tests as markdown tables",
    )
    study.add_argument(
        "--compare",
        nargs="+",
        metavar="DIR",
        default=None,
        help="run nothing: print the variant x world table of these finished studies (each "
        "DIR/study.json): agreement, rating, attempts, per-patient SD and model distance, "
        "with the paired difference from frozen (default: none)",
    )
    study.add_argument(
        "--retest",
        action="store_true",
        help="run no replication: recompute the tests of the finished study in OUT from its "
        "therapist.csv and sessions.csv with this version's statistics, rewrite study.json, "
        "then print the tables as --table does",
    )
    study.add_argument("--quiet", action="store_true", help="no progress bar")
    study.set_defaults(func=cmd_study)


def cmd_benchmark(args: argparse.Namespace) -> int:
    from caresser_gym.baselines.benchmark import DEFAULT, FULL, QUICK, parse_setting, run_benchmark
    from caresser_gym.sweep.engines import WorkerDied

    if args.compare:
        return _print_comparison(args.compare)
    if args.quick and args.full:
        raise ValueError("give --quick or --full, not both")
    if args.learner and args.rl_methods:
        raise ValueError(
            "--rl-methods picks built-in learners, which --learner replaces: give one of them"
        )
    if args.rationality is not None:
        check_number("rationality", args.rationality, low=0, low_open=True)
    grid = QUICK if args.quick else FULL if args.full else DEFAULT
    grid = grid.with_options(
        seeds=args.seeds,
        settings=None if args.settings is None else [parse_setting(s) for s in args.settings],
        demonstrations=args.demonstrations,
        env_steps=args.env_steps,
        rl_methods=args.rl_methods,
        learners=args.learner,
        # A path of the command line is relative to the current directory (a spec's would be
        # relative to its sweep directory).
        tensorboard=str(Path(args.tensorboard).resolve()) if args.tensorboard else None,
        # The default is left out of the cells' parameters: the same grid as without the flag.
        irl_policy=None if args.irl_policy == _IRL_POLICIES[0] else args.irl_policy,
        rationality=args.rationality,
    )
    options = [
        "--quick" if args.quick else "--full" if args.full else "",
        f"--out {args.out}",
        f"--settings {' '.join(args.settings)}" if args.settings else "",
        f"--demonstrations {' '.join(map(str, args.demonstrations))}"
        if args.demonstrations
        else "",
        f"--env-steps {' '.join(map(str, args.env_steps))}" if args.env_steps else "",
        f"--rl-methods {' '.join(args.rl_methods)}" if args.rl_methods else "",
        f"--learner {' '.join(args.learner)}" if args.learner else "",
        f"--engine {args.engine}" if args.engine != "local" else "",
        f"--workers {args.workers}" if args.workers is not None else "",
        f"--seeds {args.seeds}" if args.seeds is not None else "",
        f"--tensorboard {args.tensorboard}" if args.tensorboard else "",
        f"--irl-policy {args.irl_policy}" if args.irl_policy != _IRL_POLICIES[0] else "",
        f"--rationality {args.rationality:g}" if args.rationality is not None else "",
    ]
    command = " ".join(["caresser benchmark", *filter(None, options)])
    try:
        report = run_benchmark(
            args.out,
            grid=grid,
            engine=args.engine,
            workers=args.workers,
            fresh=args.fresh,
            progress=not args.quiet,
            command=command,
            figures=figure_output(args),
        )
    except KeyboardInterrupt:
        print("interrupted; rerun the same command to resume", file=sys.stderr)
        return 130
    except WorkerDied as err:
        print(f"caresser benchmark: error: {err}", file=sys.stderr)
        return 1
    print(
        f"benchmark -> {args.out}: {report.cells} cells ({report.ran} run now, {report.skipped} "
        f"done before, {report.failed} failed) in {report.seconds:.1f} s "
        f"({report.cpu_seconds / 60:.1f} CPU-minutes in the cells)"
    )
    print(
        f"results: {args.out}/results.csv; summary: {args.out}/summary.md; plots: {args.out}/plots/"
    )
    if report.failed:
        print(
            f"{report.failed} cells failed (tracebacks in {args.out}/sweep/errors/); rerun the same "
            "command to retry them",
            file=sys.stderr,
        )
        return 1
    return 0


def _print_comparison(paths: list[str]) -> int:
    """``caresser benchmark --compare RESULTS.csv ...``: the results merged, one IQM table."""
    from caresser_gym.baselines.evaluation import (
        comparison_markdown,
        comparison_table,
        merge_results,
        read_results,
    )

    for path in paths:
        if not Path(path).is_file():
            raise ValueError(f"--compare: {path} is not a file (give results.csv files)")
    merged = merge_results(*(read_results(path) for path in paths))
    print(
        "Normalised return (random 0, optimal 1): interquartile mean over seeds [95% "
        "percentile bootstrap interval], per setting and over all settings (stratified)."
    )
    print()
    print(comparison_markdown(comparison_table(merged)), end="")
    return 0


_RL_METHODS = ("ppo", "a2c", "dqn", "q_learning")
"""baselines.RL_METHODS, spelt out: the parser does not import the benchmark (seconds)."""
_IRL_POLICIES = ("stationary", "time-dependent")
"""baselines.regimes.IRL_POLICIES, spelt out for the same reason."""
_BENCHMARK_OUT = "runs/benchmark"
"""baselines.benchmark.DEFAULT_OUT, spelt out for the same reason."""


def _learner(text: str) -> str:
    """``--learner``: ``MODULE:FACTORY`` (imported and checked when the grid is built)."""
    from caresser_gym.plugins import is_plugin

    if not is_plugin(text):
        raise argparse.ArgumentTypeError(f"a learner must be MODULE:FACTORY, got {text!r}")
    return text


def _add_benchmark_parser(commands) -> None:
    bench = commands.add_parser(
        "benchmark",
        help="the IRL-versus-RL benchmark: its table and plots",
        description="Run the IRL-versus-RL benchmark grid (README 'IRL versus RL': tasks x "
        "ground truths x experts x methods x information regimes x budgets x seeds) on the "
        "sweep runner; rows are saved as cells finish and a rerun resumes. Writes "
        "OUT/results.csv, OUT/summary.md (mean and 95% CI), OUT/irl_histories.jsonl and "
        "OUT/plots/.",
    )
    bench.add_argument(
        "--quick",
        action="store_true",
        help="the small grid (2 tasks, 2 seeds, small budgets; a few minutes) instead of the "
        "published one (7 settings, 10 seeds, RL up to 10,000 steps)",
    )
    bench.add_argument(
        "--full",
        action="store_true",
        help="the larger grid (9 settings, RL up to 30,000 steps; about 4x the CPU time)",
    )
    bench.add_argument(
        "--out",
        default=_BENCHMARK_OUT,
        help=f"the benchmark folder (default {_BENCHMARK_OUT})",
    )
    bench.add_argument(
        "--engine",
        choices=["local", "ray"],
        default="local",
        help="local process pool, or Ray (the distributed extra) (default local)",
    )
    bench.add_argument(
        "--workers",
        type=_bounded("--workers"),
        default=None,
        help="worker processes (default: the CPUs available)",
    )
    bench.add_argument(
        "--seeds",
        type=_bounded("--seeds"),
        default=None,
        help="seeds per cell (default 10, --quick 2)",
    )
    bench.add_argument(
        "--settings",
        nargs="+",
        default=None,
        metavar="TASK:TRUTH:EXPERT",
        help="replace the grid's settings, e.g. caresser-default:therapist:therapist "
        "frozenlake:env:soft-optimal (default: the grid's)",
    )
    bench.add_argument(
        "--demonstrations",
        nargs="+",
        type=_bounded("--demonstrations"),
        default=None,
        metavar="N",
        help="replace the grid's demonstration budgets (default 3 10 30 100 300)",
    )
    bench.add_argument(
        "--env-steps",
        nargs="+",
        type=_bounded("--env-steps"),
        default=None,
        metavar="K",
        help="replace the grid's environment-step budgets (default 1000 3000 10000)",
    )
    bench.add_argument(
        "--rl-methods",
        nargs="+",
        default=None,
        choices=_RL_METHODS,
        metavar="METHOD",
        help=f"replace the grid's RL methods, from {', '.join(_RL_METHODS)} (default: all)",
    )
    bench.add_argument(
        "--learner",
        nargs="+",
        type=_learner,
        default=None,
        metavar="MODULE:FACTORY",
        help="run learners of your own (factory() returns one; caresser_gym.baselines.learners "
        "says what it receives and returns) in their regimes at the grid's budgets, instead of "
        "the built-in learners (the references stay); MODULE must import in the worker "
        "processes, e.g. PYTHONPATH=. (default: the built-in learners)",
    )
    bench.add_argument(
        "--compare",
        nargs="+",
        default=None,
        metavar="RESULTS.csv",
        help="run nothing: merge these results.csv files (e.g. your learner's and the published "
        "grid's; one benchmark version) and print one table, the IQM over seeds with 95%% "
        "bootstrap intervals per setting (default: run the grid)",
    )
    bench.add_argument(
        "--irl-policy",
        choices=_IRL_POLICIES,
        default=_IRL_POLICIES[0],
        help="the policy MCE-IRL plays from its learnt reward: the first step's greedy action at "
        "every step (the published grid's; a stationary policy like every other learner's) or "
        "value iteration's greedy action for the steps left (like the optimal reference)",
    )
    bench.add_argument(
        "--rationality",
        type=_number,
        default=None,
        metavar="BETA",
        help="beta of every soft-optimal expert (default: each task's own, "
        "caresser_gym.baselines.tasks.DEFAULT_RATIONALITY)",
    )
    bench.add_argument(
        "--tensorboard",
        default=None,
        metavar="DIR",
        help="write SB3's TensorBoard logs there (default: none)",
    )
    bench.add_argument("--fresh", action="store_true", help="discard the results already in OUT")
    bench.add_argument("--quiet", action="store_true", help="no progress bar")
    add_figure_options(bench)
    bench.set_defaults(func=cmd_benchmark)


def cmd_app(args: argparse.Namespace) -> int:
    import dataclasses

    from caresser_gym.app.server import serve

    config = dataclasses.replace(_config(args), timeout=args.timeout)
    # An OSError (the port taken, say) is a one-line error in main().
    serve(
        None if args.clinic else args.run,
        clinic=args.clinic,
        host=args.host,
        port=args.port,
        seed=args.seed,
        config=config,
        quiet=args.quiet,
        language=args.language,
    )
    return 0


def _add_app_parser(commands) -> None:
    from caresser_gym.task.exercise import DEFAULT_TIMEOUT

    app = commands.add_parser(
        "app",
        help="the session app: questionnaire, therapist and robot sessions in a browser",
        description="Serve the in-situ session app (needs the 'app' extra): the therapist's page "
        "(questionnaire, therapist sessions, robot sessions with ratings, history and plots) and "
        "the patient's page (the board on a tablet). After each robot session the therapist "
        "completes and closes the report sheet (ratings, corrections), then Alg. 3 updates the "
        "policy; every version is kept in --run (the run directory of caresser run, which caresser "
        "update continues), or in one run directory per patient of --clinic.",
    )
    where = app.add_mutually_exclusive_group()
    where.add_argument(
        "--run", default="runs/app", help="run directory of one patient (default runs/app)"
    )
    where.add_argument(
        "--clinic",
        default=None,
        help="a clinic's folder instead: a patient list (create, open, archive), each patient "
        "a run directory in it (default none: one patient, --run)",
    )
    app.add_argument(
        "--host",
        default="127.0.0.1",
        help="address to listen on (default 127.0.0.1); any other needs the printed access token",
    )
    app.add_argument(
        "--port", type=_port, default=8000, help="port; 0 picks a free one (default 8000)"
    )
    app.add_argument(
        "--seed", type=_seed, default=0, help="seed of the run's boards and learning (default 0)"
    )
    app.add_argument(
        "--timeout",
        type=_number,
        default=DEFAULT_TIMEOUT,
        help="seconds without a move before it counts as a failed attempt",
    )
    app.add_argument(
        "--timing",
        action="store_true",
        help="a run that learns when to assist (as caresser run --timing): before each move the "
        "therapist chooses the level and the wait (now, after T/3, after 2T/3), or starts the "
        "robot's planned ones or overrides the wait; the patient's page offers the help at that "
        "moment if no token was picked (docs/design/timing.md)",
    )
    app.add_argument(
        "--language",
        default="en",
        help="the patient's language: a catalogue in caresser_gym/app/locale/<language>/ "
        "(default en; a translated copy of caresser_app.pot adds one)",
    )
    _add_loop_options(app)
    _add_adapt_option(app, "the therapist's page shows it and why, to accept or override")
    app.set_defaults(func=cmd_app)


def _answer(text: str) -> tuple[str, str | float]:
    """``--set PATH=VALUE``: a score or the digits as a finite number, the rule or the
    patient as text."""
    path, sep, value = text.partition("=")
    if not sep or not path:
        raise argparse.ArgumentTypeError(f"expected PATH=VALUE, got {text!r}")
    if path in ("exercise.rule", "patient"):
        return path, value
    number = finite_decimal(value)
    if math.isnan(number):
        raise argparse.ArgumentTypeError(f"{path} must be a finite number, got {value!r}")
    return path, int(number) if number.is_integer() else number


def cmd_questionnaire(args: argparse.Namespace) -> int:
    from caresser_gym.personas import PERSONAS, questionnaire_from_persona

    if args.list_personas:
        for persona in PERSONAS.values():
            print(f"{persona.name:<20} {persona.title}")
        return 0
    if args.from_persona is None:
        raise ValueError("--from-persona NAME is needed (--list-personas lists them)")
    out = Path(args.out)
    if out.exists() and not args.force:
        raise ValueError(f"--out {str(out)!r} exists; --force replaces it")
    edits = dict(args.set)
    if len(edits) != len(args.set):
        twice = sorted({p for p, _ in args.set if [q for q, _ in args.set].count(p) > 1})
        raise ValueError(f"--set gives {twice} more than once")
    q = questionnaire_from_persona(args.from_persona, edits, patient=args.patient)
    q.save(out)
    edited = ", ".join(q.origin.edited) or "none"
    print(f"questionnaire from persona {args.from_persona!r} -> {out}; answers changed: {edited}")
    return 0


def _add_questionnaire_parser(commands) -> None:
    questionnaire = commands.add_parser(
        "questionnaire",
        help="a questionnaire started from a persona and edited, to a file",
        description="Start the therapist questionnaire from a persona (a typical patient of a "
        "diagnosis group: caresser_gym.personas), change the answers that do not fit the "
        "patient with --set, and write it to --out; the file records the persona and the "
        "answers changed. Put it in a patient folder as questionnaire.json for 'caresser run "
        "--patient'.",
    )
    questionnaire.add_argument(
        "--from-persona",
        metavar="NAME",
        default=None,
        help="the persona to start from (default none: needed unless --list-personas)",
    )
    questionnaire.add_argument(
        "--set",
        metavar="PATH=VALUE",
        type=_answer,
        action="append",
        default=[],
        help="set one answer, by its path in the file: correct_at_attempt.att_1=3, "
        "correct_at_state.end=4, correct_after_level.lev_2=2, offer_level.att_1.lev_0=5, "
        "exercise.rule=sort_descending, exercise.digits=2; repeatable (default none: the persona "
        "as it is)",
    )
    questionnaire.add_argument(
        "--patient", default=None, help="the patient's identifier (default: the persona's)"
    )
    questionnaire.add_argument(
        "--out",
        default="questionnaire.json",
        help="the questionnaire file to write (default questionnaire.json)",
    )
    questionnaire.add_argument("--force", action="store_true", help="replace --out if it exists")
    questionnaire.add_argument(
        "--list-personas", action="store_true", help="list the personas and exit"
    )
    questionnaire.set_defaults(func=cmd_questionnaire)


def cmd_persona_study(args: argparse.Namespace) -> int:
    import warnings

    import pandas as pd

    import irl
    from caresser_gym._jax import precision
    from caresser_gym.records.folders import claim
    from caresser_gym.records.io import atomic_path, write_text_atomic
    from caresser_gym.studies.personas import (
        PERSONA_STUDY_DIRECTORY,
        PERSONA_STUDY_FORMAT,
        answers_by_group,
        markdown,
        persona_replication,
        persona_table,
    )

    out = Path(args.out)
    seeds = range(args.seed, args.seed + args.replications)
    frames = []
    # float64 as caresser study (in float32 MCE-IRL misses its tolerance in a third of the fits)
    with (
        claim(out, PERSONA_STUDY_DIRECTORY, {"format": PERSONA_STUDY_FORMAT}, name="--out"),
        precision(True),
        warnings.catch_warnings(),
        _progress(len(seeds), "replications", args.quiet) as bar,
    ):
        warnings.simplefilter("ignore", irl.ConvergenceWarning)
        for seed in seeds:
            frames.append(
                persona_replication(
                    seed, world=args.world, n_mci=args.mci, n_mild_dementia=args.mild_dementia
                )
            )
            bar.update(1)
        rows = pd.concat(frames, ignore_index=True)
        table = markdown(persona_table(rows), answers_by_group(rows))
        with atomic_path(out / "rows.csv") as tmp:
            rows.to_csv(tmp, index=False)
        write_text_atomic(out / "table.md", f"`{args.command_line}`\n\n{table}")
    print(table, end="")
    print(f"{args.replications} replications -> {out}/rows.csv, {out}/table.md")
    return 0


def _add_persona_study_parser(commands) -> None:
    from caresser_gym.patients.virtual import STUDY_SIZE

    study = commands.add_parser(
        "persona-study",
        help="what a persona saves in the virtual study",
        description="For every virtual patient of --replications replications of the study's "
        "cohort: the answers the therapist gives or changes, and the Eq. 2 agreement and model "
        "distance of the offline policy, started from his full questionnaire, the group's "
        "persona, the persona with the answers 2+ points off corrected, and uninformative "
        "answers (caresser_gym.studies.personas); after 1 and 6 therapist sessions. Means over "
        "replications with 95% t-intervals, paired differences from the full questionnaire: "
        "printed, and written to --out (rows.csv, table.md; a new or empty folder, or one an "
        "earlier persona-study wrote, whose two files are replaced).",
    )
    study.add_argument(
        "--replications",
        type=_bounded("--replications"),
        default=20,
        help="replications (seeds --seed, --seed + 1, ...) (default 20)",
    )
    study.add_argument("--seed", type=_seed, default=0, help="the first seed (default 0)")
    study.add_argument(
        "--world", type=_world, default="paper", help="virtual world (default paper)"
    )
    study.add_argument(
        "--mci",
        type=_bounded("--mci"),
        default=STUDY_SIZE["mci"],
        help="patients with mild cognitive impairment per replication",
    )
    study.add_argument(
        "--mild-dementia",
        type=_bounded("--mild-dementia"),
        default=STUDY_SIZE["mild_dementia"],
        help="patients with mild dementia per replication",
    )
    study.add_argument("--out", default="runs/personas", help="output folder")
    study.add_argument("--quiet", action="store_true", help="no progress bar")
    study.set_defaults(func=cmd_persona_study)


def build_parser() -> argparse.ArgumentParser:
    from caresser_gym import __version__
    from caresser_gym.patients.virtual import STUDY_SIZE
    from caresser_gym.sim.goal import DEFAULT_EPSILON

    parser = _Parser(
        prog="caresser",
        formatter_class=_Help,
        description="CARESSER: learn robot assistance for cognitive exercises from a therapist's "
        "knowledge and demonstrations (Andriella et al.).",
        epilog="Exit status: 0 done; 1 an operating-system error (a path that cannot be "
        "written, a directory another run holds); 2 a bad input or option; 130 interrupted.",
    )
    parser.add_argument("--version", action="version", version=f"caresser {__version__}")
    parser.add_argument(
        "--no-jax-cache",
        action="store_true",
        help="do not use JAX's persistent compilation cache (default: on, in the user's cache "
        "directory or $CARESSER_JAX_CACHE_DIR; CARESSER_JAX_CACHE=0 also turns it off)",
    )
    commands = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")

    def command(name: str, **kw) -> argparse.ArgumentParser:
        return commands.add_parser(name, formatter_class=_Help, **kw)

    run = command(
        "run",
        help="offline phase + robot sessions for one patient (the main job)",
        description="Run the CARESSER loop (Alg. 3) for one patient in simulation: the offline "
        "phase from the questionnaire and therapist sessions, then robot sessions played by the "
        "patient's hidden true model, relearning after each. Prints one row per session and "
        "writes every step's networks, episodes, reward, policy, log and measures to --out "
        "(offline_to_policy_01/, session_<played>_to_policy_<produced>/: see the README). A "
        "rerun with the same options resumes; --sessions 0 runs the offline phase only, for a "
        "real patient whose sessions 'caresser update' folds in.",
    )
    run.add_argument(
        "--patient",
        default=None,
        help="patient folder (questionnaire.json, therapist_session_*.csv, truth/) (default: "
        "the bundled patient)",
    )
    run.add_argument("--out", default="runs/default", help="run directory")
    run.add_argument(
        "--timing",
        action="store_true",
        help="learn when to assist as well as which level: GOAL's therapist waits by "
        "sim.goal.TimingRule's defaults and the robot's policy chooses a level and a moment "
        "(docs/design/timing.md)",
    )
    _add_adapt_option(
        run,
        "the next session plays it (the virtual patient responds to difficulty by assumption D1)",
    )
    run.add_argument(
        "--seed",
        type=_seed,
        default=0,
        help="seed; the same seed gives identical policies and logs",
    )
    run.add_argument(
        "--fresh",
        action="store_true",
        help="start again: delete what caresser run wrote in --out (only in a run directory; "
        "other files are kept)",
    )
    _add_loop_options(run)
    add_figure_options(run)
    run.set_defaults(func=cmd_run)

    update = command(
        "update",
        help="fold a real session's log into a run directory",
        description="Fold the log of a real robot session into a run directory: validate it "
        "(it must be the run's next session, numbered after the therapist sessions and the "
        "robot sessions so far), update the networks (Alg. 1), rerun GOAL and MCE-IRL, and "
        "write the step session_<N+k>_to_policy_<k+1>/ with the policy for the next session. "
        "Nothing in the run changes if anything is wrong. The run directory may be one of "
        "caresser app (while the app is closed: an open app holds its lock).",
    )
    update.add_argument(
        "run_dir", metavar="RUN_DIR", help="a run directory (from caresser run or caresser app)"
    )
    update.add_argument("log", metavar="LOG.csv", help="the session's log (session-log schema)")
    update.add_argument(
        "--ratings",
        metavar="RATINGS.csv",
        default=None,
        help="the therapist's report sheet of the session, as the app writes it (ratings.csv: "
        "step, rating 1-5, preferred level lev_k or empty); its corrections teach the "
        "therapist network of a run made with --therapist-update corrections (default: none)",
    )
    update.add_argument("--no-plots", action="store_true", help="do not redraw plots/run.png")
    add_figure_options(update)
    update.set_defaults(func=cmd_update)

    cohort = command(
        "cohort",
        help="the 22-patient study in simulation",
        description="Simulate the paper's study: virtual patients (10 MCI, 12 mild dementia) and "
        "their therapist; six therapist sessions then six robot sessions each. Prints the paper's "
        "measures next to this run's and writes results.json, cohort_table.md and plots. A "
        "rerun with the same options resumes.",
    )
    cohort.add_argument("--out", default="runs/cohort", help="cohort directory")
    cohort.add_argument("--seed", type=_seed, default=0, help="seed")
    cohort.add_argument(
        "--mci",
        type=_bounded("--mci"),
        default=STUDY_SIZE["mci"],
        help="patients with mild cognitive impairment",
    )
    cohort.add_argument(
        "--mild-dementia",
        type=_bounded("--mild-dementia"),
        default=STUDY_SIZE["mild_dementia"],
        help="patients with mild dementia",
    )
    _add_loop_options(cohort)
    add_figure_options(cohort)
    cohort.set_defaults(func=cmd_cohort)

    simulate = command(
        "simulate",
        help="GOAL episodes to a CSV file",
        description="Generate therapist-patient episodes with GOAL (Alg. 2) and write them in "
        "the session-log schema.",
    )
    simulate.add_argument(
        "--patient",
        default="default",
        help="'default', 'random' (uses --seed), a questionnaire .json or a patient folder",
    )
    simulate.add_argument(
        "--episodes", type=_bounded("--episodes"), default=250, help="number of exercises"
    )
    simulate.add_argument(
        "--mode",
        choices=["neutral", "help", "challenge"],
        default="neutral",
        help="performance tracker mode",
    )
    simulate.add_argument(
        "--epsilon",
        type=_number,
        default=DEFAULT_EPSILON,
        help="reshaping probability in help/challenge mode",
    )
    simulate.add_argument(
        "--argmax",
        action="store_true",
        help="most likely patient action instead of sampling (Alg. 2 as printed)",
    )
    simulate.add_argument("--out", default="episodes.csv", help="output CSV")
    simulate.add_argument(
        "--minari",
        metavar="DATASET_ID",
        default=None,
        help="also write the episodes as this Minari dataset, e.g. caresser/default-goal-v0, in "
        "the Minari datasets path ($MINARI_DATASETS_PATH or ~/.minari/datasets; the minari "
        "extra) (default: none)",
    )
    simulate.add_argument("--seed", type=_seed, default=0, help="seed")
    simulate.set_defaults(func=cmd_simulate)

    learn = command(
        "learn",
        help="MCE-IRL + value iteration from episodes to a reward and policy",
        description="Learn a reward R(s, a) by MCE-IRL from an episodes or session-log CSV on "
        "the patient's exact MDP, and the policy by value iteration; writes reward.csv and "
        "policy.json.",
    )
    learn.add_argument(
        "--episodes",
        required=True,
        help="episodes or session-log CSV (e.g. from 'caresser simulate')",
    )
    learn.add_argument(
        "--patient",
        default="default",
        help="the patient whose MDP to use (as for simulate)",
    )
    learn.add_argument("--out", default="learned", help="output folder")
    learn.add_argument("--seed", type=_seed, default=0, help="seed of a 'random' patient")
    _add_learning_options(learn.add_argument_group("learning"))
    learn.set_defaults(func=cmd_learn)

    _add_sweep_parser(commands)
    _add_study_parser(commands)
    _add_benchmark_parser(commands)
    _add_app_parser(commands)
    _add_questionnaire_parser(commands)
    _add_persona_study_parser(commands)
    for name, sub in commands.choices.items():
        sub.formatter_class = _Help
        flags = frozenset(flag for action in sub._actions for flag in action.option_strings)
        sub.set_defaults(resumable=name in RESUMABLE, flags=flags)
    return parser


def _setting_message(err, flags: set[str]) -> str:
    """A setting's range error in the CLI's words: ``--threshold must be >= 0, got -1``."""
    names = [FIELD_FLAGS.get(n, "--" + n.replace("_", "-")) for n in err.name.split(" + ")]
    if not all(name in flags for name in names):
        return str(err)
    return f"{' + '.join(names)} must be {err.expected}, got {err.value!r}"


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line; the one place where errors become one-line messages."""
    from caresser_gym._checks import SettingError

    parser = build_parser()
    args = parser.parse_args(argv)
    # what a study records as its command: this call's arguments, not the process's (a test
    # or a notebook calls main(argv) inside another program)
    args.command_line = shlex.join(["caresser", *(sys.argv[1:] if argv is None else argv)])
    if args.no_jax_cache:  # before the command imports JAX (import caresser_gym turned it on)
        from caresser_gym._jax import disable_compilation_cache

        disable_compilation_cache()
    prefix = f"caresser {args.command}: "
    try:
        return args.func(args)
    except KeyboardInterrupt:
        hint = "; rerun the same command to resume" if args.resumable else ""
        print(f"{prefix}interrupted{hint}", file=sys.stderr)
        return 130
    except SettingError as err:
        message, code = _setting_message(err, args.flags), 2
    except ValueError as err:
        message, code = str(err), 2
    except LockHeld as err:
        message, code = str(err), 1
    except OSError as err:
        where = f": {err.filename!r}" if err.filename else ""
        also = f" -> {err.filename2!r}" if getattr(err, "filename2", None) else ""
        message, code = f"{err.strerror or err}{where}{also}", 1
    print(f"{prefix}error: {' '.join(message.split())}", file=sys.stderr)
    return code


def program() -> NoReturn:
    """The ``caresser`` program (its console script, and ``python -m caresser_gym.cli``):
    :func:`main` on the process's arguments, then exit with its code.

    It freezes the heap first (``gc.freeze()``): the libraries that the commands import (JAX,
    pandas, matplotlib, pgmpy and the torch it imports) leave millions of objects, which the
    interpreter's last garbage collections would walk once more at exit for nothing, the
    process's memory going back to the system whole. That walk was 0.6 of the 6 CPU seconds
    of a small ``caresser run`` and about 2 s of a stopped ``caresser app`` (December 2026).
    What exiting does still happens: ``atexit`` handlers, objects freed by reference counting,
    the standard streams flushed; only garbage in reference cycles is left to the system, and
    the package closes every file it writes before renaming it into place.
    """
    code = main()
    gc.freeze()
    sys.exit(code)


if __name__ == "__main__":
    program()
