"""The ``caresser`` command: argument parsing only; the work is in :mod:`caresser_gym.loop`.

Commands:
  run       the main job: offline phase + robot sessions for one patient (default: bundled)
  cohort    the 22-patient study in simulation, with the paper's measures next to ours
  simulate  GOAL episodes for a patient, to a CSV file (session-log schema)
  learn     MCE-IRL + value iteration from an episodes or session-log CSV, to reward and policy
  sweep     a grid of study replications or benchmark cells, on a process pool or Ray
  benchmark the IRL-versus-RL benchmark (task suite x regimes x methods), its table and plots
  app       the session app: questionnaire, therapist and robot sessions in a browser
"""

from __future__ import annotations

import argparse
import sys
import time
import warnings
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from caresser_gym.records.lock import LockHeld

SUMMARY_COLUMNS = [
    "phase",
    "session",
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


def _config(args: argparse.Namespace):
    from caresser_gym.loop.caresser import CaresserConfig
    from caresser_gym.sim.goal import GoalConfig

    return CaresserConfig(
        goal=GoalConfig(epochs=args.epochs, runs=args.runs, epsilon=args.epsilon),
        learning=_learning_config(args),
        update=args.update,
        alpha=args.alpha,
        threshold=args.threshold,
        sessions=args.sessions,
    )


def _add_loop_options(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--no-plots", action="store_true", help="skip the PNG plots")
    parser.add_argument("--quiet", action="store_true", help="no progress bar")
    group = parser.add_argument_group("CARESSER loop")
    group.add_argument("--sessions", type=int, default=6, help="robot sessions to play (default 6)")
    group.add_argument("--epochs", type=int, default=5, help="GOAL epochs N (default 5)")
    group.add_argument("--runs", type=int, default=50, help="GOAL runs per epoch M (default 50)")
    group.add_argument(
        "--epsilon",
        type=float,
        default=0.3,
        help="GOAL's starting reshaping probability (default 0.3)",
    )
    group.add_argument(
        "--threshold",
        type=float,
        default=1.0,
        help="tracker threshold thr, in attempts (default 1)",
    )
    group.add_argument(
        "--update",
        choices=["blend", "dirichlet"],
        default="blend",
        help="network update: Alg. 1 blend or Dirichlet (default blend)",
    )
    group.add_argument(
        "--alpha", type=float, default=0.6, help="Alg. 1 learning rate (default 0.6)"
    )
    _add_learning_options(group)


def _add_learning_options(group) -> None:
    group.add_argument(
        "--discount",
        type=float,
        default=1.0,
        help="gamma; < 1 plans over an infinite horizon (default 1: the finite horizon 5K)",
    )
    group.add_argument(
        "--stochastic", action="store_true", help="Boltzmann policy instead of greedy"
    )
    group.add_argument(
        "--temperature",
        type=float,
        default=1.0,
        help="temperature of the Boltzmann policy (default 1)",
    )
    group.add_argument(
        "--irl-iterations", type=int, default=500, help="cap on MCE-IRL iterations (default 500)"
    )


def _learning_config(args: argparse.Namespace):
    from caresser_gym.learning.policy import LearningConfig

    return LearningConfig(
        infinite=args.discount < 1.0,
        discount=args.discount,
        deterministic=not args.stochastic,
        temperature=args.temperature,
        max_iterations=args.irl_iterations,
    )


def _print_table(frame, columns: list[str]) -> None:
    import pandas as pd

    shown = frame[[c for c in columns if c in frame]]
    with pd.option_context(
        "display.width", 200, "display.max_columns", 30, "display.float_format", "{:.2f}".format
    ):
        print(shown.to_string(index=False))


def cmd_run(args: argparse.Namespace) -> int:
    from tqdm import tqdm

    from caresser_gym.loop.plots import plot_run
    from caresser_gym.loop.study import run_study
    from caresser_gym.patients.profile import default_patient_dir

    patient = Path(args.patient) if args.patient else default_patient_dir()
    out = Path(args.out)
    config = _config(args)
    start = time.perf_counter()
    with tqdm(
        total=config.sessions + 1,
        desc="CARESSER sessions",
        unit="session",
        disable=args.quiet,
        file=sys.stderr,
    ) as bar:
        summary = run_study(
            patient,
            out,
            seed=args.seed,
            config=config,
            resume=not args.fresh,
            overwrite=args.fresh,
            progress=lambda metrics: bar.update(1),
        )
    if not args.no_plots:
        plot_run(summary, out / "plots" / "run.png")
    print(f"CARESSER run for {patient} (seed {args.seed}) -> {out}")
    _print_table(summary, SUMMARY_COLUMNS)
    print(
        f"done in {time.perf_counter() - start:.1f} s; artefacts in {out}/session_*/, summary.csv"
        + ("" if args.no_plots else ", plots/run.png")
    )
    return 0


def cmd_cohort(args: argparse.Namespace) -> int:
    from tqdm import tqdm

    from caresser_gym.loop.cohort import cohort_table, run_cohort
    from caresser_gym.loop.plots import plot_cohort
    from caresser_gym.records.io import markdown_table, write_text_atomic

    out = Path(args.out)
    size = {"mci": args.mci, "mild_dementia": args.mild_dementia}
    config = _config(args)
    start = time.perf_counter()
    total = (args.mci + args.mild_dementia) * (config.sessions + 1)
    with tqdm(
        total=total, desc="cohort sessions", unit="session", disable=args.quiet, file=sys.stderr
    ) as bar:
        results = run_cohort(
            out,
            seed=args.seed,
            config=config,
            size=size,
            progress=lambda name, metrics: bar.update(1),
        )
    table = cohort_table(results)
    write_text_atomic(out / "cohort_table.md", markdown_table(table))
    if not args.no_plots:
        plot_cohort(results, out / "plots")
    print(f"CARESSER cohort study, {len(results['patients'])} patients (seed {args.seed}) -> {out}")
    _print_table(table, ["measure", "paper", "this run"])
    print(f"done in {time.perf_counter() - start:.1f} s")
    return 0


def cmd_simulate(args: argparse.Namespace) -> int:
    from caresser_gym.patients.profile import load_profile
    from caresser_gym.records.logs import write_log
    from caresser_gym.sim.goal import GoalConfig, Tracker, run_goal

    profile = load_profile(args.patient, seed=args.seed if args.patient == "random" else None)
    if args.episodes < 1:
        raise ValueError(f"--episodes must be >= 1, got {args.episodes}")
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
    from caresser_gym.patients.profile import load_profile
    from caresser_gym.records.episodes import Episodes
    from caresser_gym.task.mdp import build_mdp

    profile = load_profile(args.patient, seed=args.seed if args.patient == "random" else None)
    episodes = Episodes.from_log(
        args.episodes, n_levels=profile.n_levels, max_attempts=profile.max_attempts
    )
    with warnings.catch_warnings():
        # Said below in this command's words (irl's warning names irl's arguments).
        warnings.simplefilter("ignore", irl.ConvergenceWarning)
        learned = learn(build_mdp(profile), episodes, _learning_config(args))
    out = Path(args.out)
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
    out = args.out or str(Path("runs") / "sweeps" / Path(args.spec).stem)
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
        type=int,
        default=None,
        help="worker processes / Ray CPUs (default: the CPUs available; with --address, the "
        "cluster's CPUs)",
    )
    sweep.add_argument(
        "--address",
        default=None,
        help="join this Ray cluster (e.g. 'auto' or HOST:6379, from 'ray start --head'); "
        "default: a local Ray for the sweep",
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


def cmd_benchmark(args: argparse.Namespace) -> int:
    from caresser_gym.baselines.benchmark import DEFAULT, FULL, QUICK, parse_setting, run_benchmark
    from caresser_gym.sweep.engines import WorkerDied

    if args.quick and args.full:
        raise ValueError("give --quick or --full, not both")
    grid = QUICK if args.quick else FULL if args.full else DEFAULT
    grid = grid.with_options(
        seeds=args.seeds,
        settings=None if args.settings is None else [parse_setting(s) for s in args.settings],
        demonstrations=args.demonstrations,
        env_steps=args.env_steps,
        rl_methods=args.rl_methods,
        tensorboard=args.tensorboard,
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
        f"--engine {args.engine}" if args.engine != "local" else "",
        f"--workers {args.workers}" if args.workers is not None else "",
        f"--seeds {args.seeds}" if args.seeds is not None else "",
        f"--tensorboard {args.tensorboard}" if args.tensorboard else "",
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


_RL_METHODS = ("ppo", "a2c", "dqn", "q_learning")
"""baselines.RL_METHODS, spelt out: the parser does not import the benchmark (seconds)."""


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
    bench.add_argument("--out", required=True, help="the benchmark folder")
    bench.add_argument(
        "--engine",
        choices=["local", "ray"],
        default="local",
        help="local process pool, or Ray (the distributed extra) (default local)",
    )
    bench.add_argument(
        "--workers", type=int, default=None, help="worker processes (default: the CPUs available)"
    )
    bench.add_argument(
        "--seeds", type=int, default=None, help="seeds per cell (default 10, --quick 2)"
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
        type=int,
        default=None,
        metavar="N",
        help="replace the grid's demonstration budgets (default 3 10 30 100 300)",
    )
    bench.add_argument(
        "--env-steps",
        nargs="+",
        type=int,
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
        "--tensorboard",
        default=None,
        metavar="DIR",
        help="write SB3's TensorBoard logs there (default: none)",
    )
    bench.add_argument("--fresh", action="store_true", help="discard the results already in OUT")
    bench.add_argument("--quiet", action="store_true", help="no progress bar")
    bench.set_defaults(func=cmd_benchmark)


def cmd_app(args: argparse.Namespace) -> int:
    import dataclasses

    from caresser_gym.app.server import serve

    config = dataclasses.replace(_config(args), timeout=args.timeout)
    try:
        serve(
            args.run,
            host=args.host,
            port=args.port,
            seed=args.seed,
            config=config,
            quiet=args.quiet,
        )
    except OSError as err:  # e.g. the port is taken
        print(f"caresser app: error: {err}", file=sys.stderr)
        return 2
    return 0


def _add_app_parser(commands) -> None:
    app = commands.add_parser(
        "app",
        help="the session app: questionnaire, therapist and robot sessions in a browser",
        description="Serve the in-situ session app (needs the 'app' extra): the therapist's page "
        "(questionnaire, therapist sessions, robot sessions with ratings, history and plots) and "
        "the patient's page (the board on a tablet). After each robot session Alg. 3 updates the "
        "policy; every version is kept in --run, in the layout 'caresser run' writes.",
    )
    app.add_argument(
        "--run", default="runs/app", help="run directory of one patient (default runs/app)"
    )
    app.add_argument(
        "--host",
        default="127.0.0.1",
        help="address to listen on (default 127.0.0.1); any other needs the printed access token",
    )
    app.add_argument(
        "--port", type=int, default=8000, help="port; 0 picks a free one (default 8000)"
    )
    app.add_argument(
        "--seed", type=int, default=0, help="seed of the run's boards and learning (default 0)"
    )
    app.add_argument(
        "--timeout",
        type=float,
        default=15.0,
        help="seconds without a move before it counts as a failed attempt (default 15)",
    )
    _add_loop_options(app)
    app.set_defaults(func=cmd_app)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="caresser",
        description="CARESSER: learn robot assistance for cognitive exercises from a therapist's "
        "knowledge and demonstrations (Andriella et al.).",
    )
    parser.add_argument(
        "--no-jax-cache",
        action="store_true",
        help="do not use JAX's persistent compilation cache (default: on, in the user's cache "
        "directory or $CARESSER_JAX_CACHE_DIR; CARESSER_JAX_CACHE=0 also turns it off)",
    )
    commands = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")

    run = commands.add_parser(
        "run",
        help="offline phase + robot sessions for one patient (the main job)",
        description="Run the CARESSER loop (Alg. 3) for one patient in simulation: the offline phase "
        "from the questionnaire and therapist sessions, then robot sessions played by the patient's "
        "hidden true model, relearning after each. Prints one row per session and writes every "
        "session's networks, episodes, reward, policy, log and metrics to --out.",
    )
    run.add_argument(
        "--patient",
        default=None,
        help="patient folder (questionnaire.json, therapist_session_*.csv, truth/); default: the bundled patient",
    )
    run.add_argument("--out", default="runs/default", help="run directory (default runs/default)")
    run.add_argument(
        "--seed",
        type=int,
        default=0,
        help="seed; the same seed gives identical policies and logs (default 0)",
    )
    run.add_argument(
        "--fresh",
        action="store_true",
        help="delete an existing run directory instead of resuming it",
    )
    _add_loop_options(run)
    run.set_defaults(func=cmd_run)

    cohort = commands.add_parser(
        "cohort",
        help="the 22-patient study in simulation",
        description="Simulate the paper's study: virtual patients (10 MCI, 12 mild dementia) and "
        "their therapist; six therapist sessions then six robot sessions each. Prints the paper's "
        "measures next to this run's and writes results.json, cohort_table.md and plots.",
    )
    cohort.add_argument(
        "--out", default="runs/cohort", help="output directory (default runs/cohort)"
    )
    cohort.add_argument("--seed", type=int, default=0, help="seed (default 0)")
    cohort.add_argument(
        "--mci", type=int, default=10, help="patients with mild cognitive impairment (default 10)"
    )
    cohort.add_argument(
        "--mild-dementia", type=int, default=12, help="patients with mild dementia (default 12)"
    )
    _add_loop_options(cohort)
    cohort.set_defaults(func=cmd_cohort)

    simulate = commands.add_parser(
        "simulate",
        help="GOAL episodes to a CSV file",
        description="Generate therapist-patient episodes with GOAL (Alg. 2) and write them in the session-log schema.",
    )
    simulate.add_argument(
        "--patient",
        default="default",
        help="'default', 'random' (uses --seed), a questionnaire .json or a patient folder",
    )
    simulate.add_argument(
        "--episodes", type=int, default=250, help="number of exercises (default 250)"
    )
    simulate.add_argument(
        "--mode",
        choices=["neutral", "help", "challenge"],
        default="neutral",
        help="performance tracker mode (default neutral)",
    )
    simulate.add_argument(
        "--epsilon",
        type=float,
        default=0.3,
        help="reshaping probability in help/challenge mode (default 0.3)",
    )
    simulate.add_argument(
        "--argmax",
        action="store_true",
        help="most likely patient action instead of sampling (Alg. 2 as printed)",
    )
    simulate.add_argument("--out", default="episodes.csv", help="output CSV (default episodes.csv)")
    simulate.add_argument(
        "--minari",
        metavar="DATASET_ID",
        default=None,
        help="also write the episodes as this Minari dataset, e.g. caresser/default-goal-v0, in "
        "the Minari datasets path ($MINARI_DATASETS_PATH or ~/.minari/datasets; the minari "
        "extra) (default: none)",
    )
    simulate.add_argument("--seed", type=int, default=0, help="seed (default 0)")
    simulate.set_defaults(func=cmd_simulate)

    learn = commands.add_parser(
        "learn",
        help="MCE-IRL + value iteration from episodes to a reward and policy",
        description="Learn a reward R(s, a) by MCE-IRL from an episodes or session-log CSV on the patient's "
        "exact MDP, and the policy by value iteration; writes reward.csv and policy.json.",
    )
    learn.add_argument(
        "--episodes",
        required=True,
        help="episodes or session-log CSV (e.g. from 'caresser simulate')",
    )
    learn.add_argument(
        "--patient", default="default", help="the patient whose MDP to use (as for simulate)"
    )
    learn.add_argument("--out", default="learned", help="output folder (default learned)")
    learn.add_argument("--seed", type=int, default=0, help="seed of a 'random' patient (default 0)")
    _add_learning_options(learn.add_argument_group("learning"))
    learn.set_defaults(func=cmd_learn)

    _add_sweep_parser(commands)
    _add_benchmark_parser(commands)
    _add_app_parser(commands)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.no_jax_cache:  # before the command imports JAX (import caresser_gym turned it on)
        from caresser_gym._jax import disable_compilation_cache

        disable_compilation_cache()
    try:
        return args.func(args)
    except (ValueError, LockHeld) as err:
        print(f"caresser {args.command}: error: {err}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
