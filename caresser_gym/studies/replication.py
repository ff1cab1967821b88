"""Replications of the study in simulation (Sect. 7-8), with counterfactual variants.

A replication is a pure function of ``(seed, world, variants)``: the seed draws a cohort of
virtual people (10 MCI and 12 mild-dementia patients by default, each with the therapist's
view of them), their questionnaires and their six therapist sessions; then every variant of
the robot plays its six robot sessions with the *same* people, the same therapist sessions and
the same random streams (common random numbers), so that variants are paired within a
replication. :func:`run_replication` returns the raw tables; :func:`replication_row` reduces
them to one row of measures and tests per variant (what a sweep cell records);
:func:`study_result` turns the rows of N replications into ``study.json``: each measure as the
mean and 95% t-interval over replications, each hypothesis as the fraction of replications in
which the paper's direction is significant.

Variants (:data:`VARIANTS`): ``caresser`` is the paper's loop as this package runs it
(:class:`~caresser_gym.loop.caresser.CaresserConfig` defaults); ``frozen`` plays the offline
policy in every session (what the online phase adds is ``caresser - frozen``, paired);
``literal`` is Alg. 1 as printed (no pseudo-observations in its line 5); ``dirichlet`` counts
every session on the questionnaire prior instead of blending; ``acting`` plays the MCE soft
policy and validates the learnt policy's expected attempts (a tracker that acts);
``corrections`` counts the therapist's report-sheet labels (Sect. 6.8) into the therapist
network; ``hybrid`` is :class:`~caresser_gym.loop.personalise.HybridCaresser` (beyond the
paper); ``timing`` learns when to offer as well as which level (``docs/design/timing.md``:
GOAL's therapist waits by :class:`~caresser_gym.sim.goal.TimingRule`, MCE-IRL and the policy
have a level and a moment, the patient answers on their timed dynamics). In a study with
``timing`` the virtual therapist of the therapist phase waits by the same rule on the person's
true unassisted chances, for every variant (so that ``timing`` and ``caresser`` learn from the
same therapist sessions), and every variant's robot sessions get the wait measures of
:mod:`caresser_gym.studies.waits` (a level-only robot offers now); ``timing``'s measures are
also paired with ``caresser``'s (its ``baseline``). ``adapt`` is the paper's loop with
exercise adaptation (:mod:`caresser_gym.loop.adaptation`): each robot session plays the
exercise proposed after the one before, and the person plays it by the difficulty response D1
(:mod:`caresser_gym.patients.difficulty`), so the rows record the exercise played
(``exercise``, ``exercise_step``, ``digits``). After every robot session the loop gets the
session's log and the therapist's report sheet (his ratings and corrections); only the
variants that use them are changed by them.

Random streams (:mod:`caresser_gym.patients.world`): person i's questionnaire and therapist
sessions from ``therapist_phase_rng(seed, i)``, their robot sessions from ``person_rng(seed, i,
session, stream)`` (learning, play, ratings), the same for every variant. In the ``legacy``
world the ``caresser`` variant therefore plays exactly what
:func:`caresser_gym.studies.cohort.run_cohort` plays.

JAX's precision is the caller's (``caresser study`` runs in float64: in float32 MCE-IRL misses
its tolerance in about a third of these fits).
"""

from __future__ import annotations

import dataclasses
import json
import math
import time
from collections.abc import Mapping, Sequence
from typing import Any, NamedTuple

import numpy as np
import pandas as pd

from caresser_gym import stats
from caresser_gym.bn.questionnaire import Questionnaire
from caresser_gym.learning.evaluation import action_match
from caresser_gym.loop.adaptation import AdaptationConfig
from caresser_gym.loop.caresser import UPDATE_RULES, Caresser, CaresserConfig, SessionResult
from caresser_gym.loop.personalise import HybridCaresser
from caresser_gym.patients.difficulty import DifficultyResponse, person_playing
from caresser_gym.patients.virtual import SESSIONS, STUDY_SIZE
from caresser_gym.patients.world import (
    STREAMS,
    WORLDS,
    VirtualPerson,
    cohort_of,
    is_plugin_world,
    person_rng,
    therapist_phase_rng,
    world_config,
)
from caresser_gym.records.episodes import Episodes
from caresser_gym.records.logs import with_exercise
from caresser_gym.sim.goal import TimingRule, Tracker, timed_policy
from caresser_gym.studies import waits
from caresser_gym.studies.cohort import therapist_policies
from caresser_gym.studies.metrics import (
    PAPER_MEASURES,
    expected_visits,
    hypothesis_tables,
    model_distance,
    paper_policy,
    paper_states,
    study_measures,
    visit_agreement,
)
from caresser_gym.task.mdp import ExerciseMDP, StateLayout

# --- variants -----------------------------------------------------------------------------------


@dataclasses.dataclass(frozen=True)
class Variant:
    """One way of running the robot sessions, compared on the same people.

    Attributes:
        name: its name in tables and ``study.json``.
        description: one line.
        settings: :class:`CaresserConfig` fields set over the study's base configuration
            (``"learning.<field>"`` and ``"goal.<field>"`` for the nested configs).
        loop: ``"caresser"`` (:class:`~caresser_gym.loop.caresser.Caresser`) or ``"hybrid"``
            (:class:`~caresser_gym.loop.personalise.HybridCaresser`).
        baseline: the variant this one is paired against in ``study.json``
            (``difference_from_baseline``, with the paired t-test's p-value), if any.
    """

    name: str
    description: str
    settings: tuple[tuple[str, Any], ...] = ()
    loop: str = "caresser"
    baseline: str | None = None

    def make(
        self, questionnaire: Questionnaire, logs: Sequence[Any], base: CaresserConfig
    ) -> Caresser:
        """The loop of this variant for one patient, before its offline phase."""
        if self.loop == "hybrid":
            return HybridCaresser(questionnaire, logs, self.config(base))
        return Caresser(questionnaire, logs, self.config(base))

    def config(self, base: CaresserConfig) -> CaresserConfig:
        """The loop's settings for this variant: ``base`` with :attr:`settings` applied."""
        top: dict[str, Any] = {}
        nested: dict[str, dict[str, Any]] = {"learning": {}, "goal": {}}
        for key, value in self.settings:
            outer, _, inner = key.partition(".")
            if inner:
                nested[outer][inner] = value
            else:
                top[key] = value
        for outer, changes in nested.items():
            if changes:
                top[outer] = dataclasses.replace(getattr(base, outer), **changes)
        return dataclasses.replace(base, **top)


def _rule(name: str) -> tuple[tuple[str, Any], ...]:
    return tuple(UPDATE_RULES[name].items())


VARIANTS: dict[str, Variant] = {
    v.name: v
    for v in (
        Variant("caresser", "the paper's loop (Alg. 3) with this package's defaults"),
        Variant("frozen", "the offline policy in every robot session", _rule("frozen")),
        Variant(
            "literal",
            "Alg. 1 as printed: raw session frequencies in its line 5 (no pseudo-observations)",
            _rule("literal"),
        ),
        Variant(
            "dirichlet",
            "every session counted on the questionnaire prior (Dirichlet) instead of Alg. 1",
            _rule("dirichlet"),
        ),
        Variant(
            "acting",
            "a tracker that acts: the MCE soft policy, validated by its expected attempts",
            (("learning.policy", "mce"), ("validation", "policy")),
        ),
        Variant(
            "corrections",
            "the therapist's report-sheet labels (Sect. 6.8) counted into the therapist "
            "network, Dirichlet patient updates, no tracker",
            (
                ("update", "dirichlet"),
                ("therapist_update", "corrections"),
                ("tracker", False),
            ),
        ),
        Variant(
            "hybrid",
            "beyond the paper: the therapist's labels where he spoke, a fitted challenge point "
            "on an additive-logit patient model elsewhere, no tracker",
            (("tracker", False),),
            loop="hybrid",
        ),
        Variant(
            "timing",
            "beyond the paper: learns when to offer as well as which level (the therapist's "
            "waits by TimingRule; docs/design/timing.md)",
            (("goal.timing", TimingRule()),),
            baseline="caresser",
        ),
        Variant(
            "adapt",
            "the paper's loop with exercise adaptation: when the tracker saturates, the next "
            "session plays the neighbouring exercise predicted nearest m_s (the person responds "
            "to difficulty by assumption D1)",
            (("adaptation", AdaptationConfig()),),
        ),
        Variant(
            "adapt-steep",
            "adapt with a difficulty response D1 twice as steep (0.5 logits per exercise step, "
            "1 per digit): how much the results depend on the assumption",
            (("adaptation", AdaptationConfig(DifficultyResponse(per_step=0.5, per_digit=1.0))),),
        ),
    )
}
"""The variants a study can run, by name."""

DEFAULT_VARIANTS = ("caresser", "frozen", "literal", "dirichlet")
"""The variants ``caresser study`` plays by default."""
DEFAULT_WORLD = "paper"
"""The world ``caresser study`` plays by default (one of :data:`WORLDS`)."""


def variants_named(names: Sequence[str]) -> dict[str, Variant]:
    """The variants called ``names``, in that order.

    Raises:
        ValueError: an unknown or repeated name, or no name at all.
    """
    names = list(names)
    unknown = [n for n in names if n not in VARIANTS]
    if unknown:
        raise ValueError(f"unknown variant(s) {unknown}; known: {sorted(VARIANTS)}")
    if not names or len(set(names)) != len(names):
        raise ValueError(f"variants must be one or more distinct names, got {names}")
    return {n: VARIANTS[n] for n in names}


STUDY_SESSIONS = SESSIONS
"""Therapist sessions per person (Sect. 6.7)."""


# --- one replication ----------------------------------------------------------------------------


class ReplicationTables(NamedTuple):
    """The raw tables of one replication.

    Attributes:
        therapist: one row per patient x therapist session.
        sessions: one row per variant x patient x robot session.
        policies: ``therapist_levels`` / ``therapist_visits`` (P, N, S): Fig. 12a's policies
            (the therapist network's preferred level after each therapist session) and their
            expected visits on the true patient; ``<variant>_levels`` / ``<variant>_visits``
            (P, R, S): the robot's greedy policy in each robot session and its expected visits.
        seconds: wall-clock seconds per variant (the only part that is not reproducible).
        layout: the people's state layout; n_levels: L.
    """

    therapist: pd.DataFrame
    sessions: pd.DataFrame
    policies: dict[str, np.ndarray]
    seconds: dict[str, float]
    layout: StateLayout
    n_levels: int


def _session_columns(person: VirtualPerson, session: int, played: Episodes) -> dict[str, Any]:
    """What one played session was: who, which session, its score and the levels given."""
    real = played.mask[0]
    return {
        "patient": person.index,
        "name": person.name,
        "group": person.group,
        "session": session,
        "attempts": int(played.attempts[0]),
        "mistakes": int(played.mistakes[0]),
        "timeouts": int(played.timeouts[0]),
        "mean_level": float(played.actions[0, real].mean()),
        **{f"lev_{k}": int(c) for k, c in enumerate(played.level_counts[0])},
    }


def _validated(result: SessionResult, caresser: Caresser) -> bool:
    """Whether the validation loop's criterion (``config.validation``) holds for the run a
    reshaping session's policy was learnt from."""
    c = caresser.config
    if c.validation == "policy":  # the learnt policy's expected attempts, as the loop judged
        return bool(abs(result.planned_attempts - caresser.expected_score) <= c.threshold)
    mdp = ExerciseMDP.from_outcome_table(result.outcome_table, timing=c.goal.timing is not None)
    return bool(caresser.criterion(mdp)(result.episodes).met)


def _episode(person: VirtualPerson, log: pd.DataFrame) -> Episodes:
    return Episodes.from_log(log, n_levels=person.n_levels, max_attempts=person.layout.max_attempts)


def _therapist_session(
    person: VirtualPerson, session: int, rng: np.random.Generator, timing: TimingRule | None
) -> pd.DataFrame:
    """The therapist's session ``session``; with ``timing`` he waits by that rule on the
    person's true unassisted chances that session (``docs/design/timing.md``, A8), and the
    log carries his waits."""
    if timing is None:
        return person.therapist_session(session, rng)
    moments = timing.moments(person.outcome_table("therapist", session))
    policy = timed_policy(person.demonstration_policy(session), moments)
    return person.play("therapist", session, policy, rng)


def _therapist_phase(
    person: VirtualPerson, seed: int, sessions: int, timing: TimingRule | None = None
):
    rng = therapist_phase_rng(seed, person.index)
    questionnaire = person.questionnaire(rng)
    logs = [_therapist_session(person, k, rng, timing) for k in range(1, sessions + 1)]
    rows = []
    for k, log in enumerate(logs, start=1):
        played = _episode(person, log)
        real = played.mask[0]
        states, levels = played.states[0, real], played.actions[0, real]
        preferred = person.preference("therapist", k)[states]
        rows.append(
            _session_columns(person, k, played)
            | {
                "demo_agreement": float(np.mean(levels == preferred)),
                "slot": person.slot,
                "morning": person.morning,
            }
        )
    return questionnaire, logs, rows


def _robot_phase(
    person: VirtualPerson,
    variant: Variant,
    caresser: Caresser,
    seed: int,
    sessions: int,
    timing: TimingRule | None = None,
):
    """Every robot session of one variant for one person: the session rows, (N, S) greedy
    levels and (N, S) expected visits; with the study therapist's ``timing`` rule the rows
    have :data:`caresser_gym.studies.waits.SESSION_COLUMNS` too."""
    layout, n_levels = person.layout, person.n_levels
    live, paper = np.flatnonzero(layout.reachable), paper_states(layout)

    def rng(session: int, stream: str) -> np.random.Generator:
        return person_rng(seed, person.index, session, STREAMS[stream])

    rows, levels, visits = [], [], []
    result = caresser.offline(rng(0, "learning"))
    adaptation, exercise = caresser.config.adaptation, caresser.own_exercise
    for k in range(1, sessions + 1):
        policy = result.learned.policy
        # exercise adaptation: the person on the exercise proposed after the session before
        player = (
            person if adaptation is None else person_playing(person, exercise, adaptation.response)
        )
        # A timed policy (3 L actions) is judged by its levels whatever their moment.
        level_probs = waits.level_probabilities(policy.probabilities, n_levels)
        greedy = level_probs.argmax(axis=1)
        truth = player.outcome_table("robot", k)
        preferred = player.preference("robot", k)
        log = player.play("robot", k, policy, rng(k, "play"))
        if adaptation is not None:
            log = with_exercise(log, exercise.rule, exercise.digits)
        played = _episode(person, log)
        sheet = player.rate("robot", k, log, rng(k, "ratings"))
        seen = expected_visits(truth, policy.probabilities)  # on the timed dynamics if timed
        on_paper = paper_policy(greedy, seen, layout, n_levels)
        preferred_paper = paper_policy(preferred, seen, layout, n_levels)
        reshaping = result.mode is not Tracker.NEUTRAL
        rows.append(
            {"variant": variant.name}
            | _session_columns(person, k, played)
            | {
                "rating": float(np.mean(sheet.ratings)),
                "agreement": action_match(greedy, preferred, live),
                "agreement_paper": float(np.mean(on_paper[paper] == preferred_paper[paper])),
                "agreement_visit": visit_agreement(level_probs, preferred, seen),
                "distance": model_distance(result.outcome_table, truth),
                "goal_mean": float(result.episodes.attempts.mean()),
                "planned_attempts": result.planned_attempts,
                "true_expected_attempts": float(seen.sum()),
                "mode": result.mode.value,
                "epsilon": float(result.epsilon) if reshaping else 0.0,
                "validated": _validated(result, caresser) if reshaping else True,
                "irl_converged": bool(result.learned.converged),
            }
        )
        if timing is not None:
            timed = Episodes.from_log(
                log, n_levels=n_levels, max_attempts=layout.max_attempts, timing=True
            )
            # What GOAL's therapist demonstrated: the timed loop's waits (the therapist's
            # logged ones, the rule elsewhere: Caresser.goal_timing); the rule for a level-only
            # loop, whose GOAL offers at once.
            demonstrated = timing if result.timing is None else result.timing
            rows[-1] |= waits.session_waits(
                timed,
                policy.probabilities,
                timing.moments(truth),
                demonstrated.moments(result.outcome_table),
                layout,
                n_levels,
            )
        if adaptation is not None:
            rows[-1] |= {
                "exercise": exercise.label,
                "exercise_step": exercise.step,
                "digits": exercise.digits,
            }
        levels.append(greedy)
        visits.append(seen)
        if k < sessions:  # the therapist's report sheet goes with the log (Sect. 6.8)
            result = caresser.update(
                log, rng(k, "learning"), ratings=sheet.ratings, corrections=sheet.corrections
            )
            if result.proposal is not None:
                exercise = result.proposal.proposed
    return rows, np.stack(levels), np.stack(visits)


def therapist_timing(variants: Sequence[Variant], config: CaresserConfig) -> TimingRule | None:
    """When the study's virtual therapist offers his level: the timing rule of the timed
    variants among ``variants`` (those whose GOAL therapist waits), None (at once) if none is.

    Raises:
        ValueError: timed variants with different rules (one therapist cannot follow both).
    """
    rules = {v.config(config).goal.timing for v in variants} - {None}
    if len(rules) > 1:
        raise ValueError(
            f"the variants' therapists wait by different rules: {sorted(map(repr, rules))}"
        )
    return next(iter(rules), None)


def run_replication(
    seed: int,
    *,
    world: str = "legacy",
    variants: Sequence[str] = DEFAULT_VARIANTS,
    config: CaresserConfig = CaresserConfig(),
    n_mci: int = STUDY_SIZE["mci"],
    n_mild_dementia: int = STUDY_SIZE["mild_dementia"],
) -> ReplicationTables:
    """One replication of the study: the cohort, its therapist phase, every variant's robot
    sessions on the same people. With a timed variant the therapist waits in the therapist
    phase (:func:`therapist_timing`; the module docstring).

    Args:
        seed: the replication's seed; the same arguments give identical tables.
        world: the virtual world: a name (:data:`caresser_gym.patients.world.WORLDS`) or
            ``MODULE:FACTORY``, a world defined outside the package
            (:func:`caresser_gym.patients.world.cohort_of`).
        variants: names from :data:`VARIANTS`.
        config: the base loop settings (each variant sets its own fields over them);
            ``config.sessions`` robot sessions are played.
        n_mci, n_mild_dementia: patients per group.

    Returns:
        The :class:`ReplicationTables`.
    """
    chosen = variants_named(variants)
    if n_mci < 0 or n_mild_dementia < 0 or n_mci + n_mild_dementia < 2:
        raise ValueError(
            "a replication needs at least two patients (n_mci + n_mild_dementia >= 2), got "
            f"n_mci={n_mci!r}, n_mild_dementia={n_mild_dementia!r}"
        )
    if config.sessions < 3:
        raise ValueError(f"config.sessions must be >= 3 (Friedman's test), got {config.sessions}")
    timing = therapist_timing(chosen.values(), config)
    if timing is not None and is_plugin_world(world):
        raise ValueError(
            f"the timing variant needs a therapist who waits, which a world defined outside "
            f"the package ({world!r}) does not provide: use one of {sorted(WORLDS)}"
        )
    people = cohort_of(world, seed, n_mci, n_mild_dementia)
    therapist_rows, session_rows = [], []
    policies: dict[str, list[np.ndarray]] = {"therapist_levels": [], "therapist_visits": []}
    seconds = dict.fromkeys(chosen, 0.0)
    for person in people:
        questionnaire, logs, rows = _therapist_phase(person, seed, STUDY_SESSIONS, timing)
        therapist_rows += rows
        fitted = therapist_policies(Caresser(questionnaire, logs, config))
        policies["therapist_levels"].append(fitted)
        policies["therapist_visits"].append(
            np.stack(
                [
                    expected_visits(
                        person.outcome_table("therapist", k),
                        np.eye(person.n_levels)[fitted[k - 1]],
                    )
                    for k in range(1, STUDY_SESSIONS + 1)
                ]
            )
        )
        for variant in chosen.values():
            began = time.perf_counter()
            caresser = variant.make(questionnaire, logs, config)
            rows, levels, visits = _robot_phase(
                person, variant, caresser, seed, config.sessions, timing
            )
            session_rows += rows
            policies.setdefault(f"{variant.name}_levels", []).append(levels)
            policies.setdefault(f"{variant.name}_visits", []).append(visits)
            seconds[variant.name] += time.perf_counter() - began
    return ReplicationTables(
        pd.DataFrame(therapist_rows),
        pd.DataFrame(session_rows),
        {name: np.stack(arrays) for name, arrays in policies.items()},
        seconds,
        people[0].layout,
        people[0].n_levels,
    )


# --- one row per replication --------------------------------------------------------------------

_LIST_FIELDS = ("df", "beta_ci", "consecutive_p", "paired_ci")
"""Hypothesis fields that are lists; a row keeps them as JSON strings."""


def replication_row(tables: ReplicationTables) -> dict[str, Any]:
    """The measures and tests of one replication, one flat row (a sweep cell's result).

    Columns: ``<variant>.<measure>`` (:func:`caresser_gym.studies.metrics.study_measures`) and
    ``<variant>.<H>.<field>`` (:func:`caresser_gym.studies.metrics.hypothesis_tables`; list
    fields as JSON strings), plus ``n_patients``.
    """
    t = tables.therapist
    row: dict[str, Any] = {"n_patients": int(t["patient"].nunique())}
    p = tables.policies
    for name, s in tables.sessions.groupby("variant", sort=False):
        measures = study_measures(
            t,
            s,
            p["therapist_levels"],
            p["therapist_visits"],
            p[f"{name}_levels"],
            p[f"{name}_visits"],
            tables.layout,
            tables.n_levels,
        )
        if "offers_saved" in s:  # the therapist waited: every variant's timing measures
            measures |= waits.wait_measures(s)
        row |= {f"{name}.{k}": v for k, v in measures.items()}
        for hypothesis, fields in hypothesis_tables(t, s).items():
            for key, value in fields.items():
                value = json.dumps(value) if key in _LIST_FIELDS else value
                row[f"{name}.{hypothesis}.{key}"] = value
    return row


# --- the study over replications -----------------------------------------------------------------


def not_simulated(world: str) -> dict[str, str]:
    """What a study in ``world`` cannot test, and why (``study.json``'s ``not_simulated``)."""
    if is_plugin_world(world):
        return {
            "H2": "workload (NASA-TLX, Sect. 8.3.3): the study measures none",
            "time_of_day": f"{world} is a world defined outside the package: what its time of "
            "day does, and every other assumption, is its author's to state",
        }
    config = world_config(world)
    if config.afternoon or config.therapist_fatigue:
        time_of_day = (
            "the morning / afternoon effects of Sect. 8.3.2 are in this world by assumption "
            f"(afternoon patients lose {config.afternoon:g} logits, the therapist's choices "
            f"are tempered by a fatigue of {config.therapist_fatigue:g} per slot), so H3's "
            "time-of-day terms only return what was put in"
        )
    else:
        time_of_day = (
            "this world has no time of day: H3's morning term (the paper's model, kept for its "
            "F(3, 40)) can only be noise here"
        )
    return {
        "H2": "workload (NASA-TLX, Sect. 8.3.3): nothing in the virtual world produces a "
        "workload, so the simulation cannot speak to it",
        "time_of_day": time_of_day,
    }


STUDY_FORMAT = "caresser-study/1"


_UNIT_MEASURES = (
    "share_",
    "robot_share_",
    "therapist_share_",
    "agreement",
    "demo_agreement",
    "wait_agreement",
)
"""Prefixes of measures that are shares of moves or states, in [0, 1]."""
_UNIT_RATES = ("validation_rate", "irl_convergence_rate")


def measure_bounds(name: str) -> tuple[float, float] | None:
    """The range a study measure cannot leave (None: unbounded above, or not a known kind).

    Shares, agreements, rates and the TV distance lie in [0, 1] (their ``_change`` in
    [-1, 1]); ratings in [1, 5] (``rating_change`` in [-4, 4]); attempts, offers and SDs are
    >= 0.
    """
    change = name.endswith("_change")
    if name.startswith(_UNIT_MEASURES) or name in _UNIT_RATES or name.startswith("distance"):
        return (-1.0, 1.0) if change else (0.0, 1.0)
    if name.startswith("rating"):
        return (-4.0, 4.0) if change else (1.0, 5.0)
    if name.endswith(("_attempts", "_sd")) or name.startswith(("attempts_", "offers_")):
        return (0.0, math.inf)
    return None


def _difference_bounds(bounds: tuple[float, float] | None) -> tuple[float, float] | None:
    """The range of a paired difference of two measures in ``bounds``."""
    if bounds is None:
        return None
    low, high = bounds
    return (low - high, high - low)


def _interval(
    values: Any, paper: float | None = None, bounds: tuple[float, float] | None = None
) -> dict[str, float | None]:
    i = stats.mean_interval(np.asarray(values, dtype=np.float64), bounds=bounds)

    def clean(x: float) -> float | None:
        return None if not math.isfinite(x) else float(x)

    return {
        "mean": clean(i.mean),
        "ci_low": clean(i.low),
        "ci_high": clean(i.high),
        "n": i.n,
        "paper": paper,
    }


def _paired(
    values: Any, baseline: Any, bounds: tuple[float, float] | None
) -> dict[str, float | None]:
    """The paired difference ``values - baseline`` over replications (the same people and
    streams in both): its mean and 95% interval, and the paired t-test's p-value (null where a
    replication lacks the measure)."""
    a, b = np.asarray(values, dtype=np.float64), np.asarray(baseline, dtype=np.float64)
    out = _interval(a - b, bounds=_difference_bounds(bounds))
    del out["paper"]
    finite = np.isfinite(a) & np.isfinite(b)
    p = stats.paired_difference(a, b).p_value if finite.all() and a.size >= 2 else math.nan
    return out | {"p_value": None if not math.isfinite(p) else float(p)}


HYPOTHESES = ("H1", "H3", "H4", "H5")
"""The paper's testable hypotheses (H2, workload, is not simulated)."""


def _summaries(per_replication: Mapping[str, Sequence[dict[str, Any]]]) -> dict[str, Any]:
    """Each hypothesis's results over the replications, summarised, with the paper's test."""
    return {
        h: _json_safe(
            stats.summarise_hypothesis(per_replication[h]) | {"paper": stats.PAPER_TESTS[h]}
        )
        for h in HYPOTHESES
    }


def _hypotheses(rows: pd.DataFrame, variant: str) -> dict[str, Any]:
    per_replication: dict[str, list[dict[str, Any]]] = {}
    for hypothesis in HYPOTHESES:
        prefix = f"{variant}.{hypothesis}."
        columns = [c for c in rows.columns if c.startswith(prefix)]
        results = per_replication.setdefault(hypothesis, [])
        for _, r in rows[columns].iterrows():
            fields = {c[len(prefix) :]: r[c] for c in columns if not pd.isna(r[c])}
            for key in _LIST_FIELDS:
                if key in fields and isinstance(fields[key], str):
                    fields[key] = json.loads(fields[key])
            results.append(fields)
    return _summaries(per_replication)


def retest(study: Mapping[str, Any], therapist: pd.DataFrame, sessions: pd.DataFrame) -> dict:
    """``study.json`` with every variant's tests recomputed from the per-patient tables.

    The tests of H1, H3, H4, H5 need only each patient's sessions (``therapist.csv``: the
    therapist phase; ``sessions.csv``: every variant's robot sessions), which a study keeps, so
    a change of the statistics (the paired TOST of H4, say) is applied to a finished study
    without simulating it again. The measures are left as they are.

    Args:
        study: a ``study.json`` (:func:`study_result`).
        therapist: its ``therapist.csv`` (a ``replication`` column, one row per patient and
            session).
        sessions: its ``sessions.csv`` (``replication`` and ``variant`` columns).

    Returns:
        A new study dictionary; ``tests_recomputed`` records the tables it came from.

    Raises:
        ValueError: the tables do not hold the study's replications or variants.
    """
    seeds = sorted(int(r) for r in therapist["replication"].unique())
    if len(seeds) != study["replications"]:
        raise ValueError(
            f"therapist.csv holds {len(seeds)} replications, study.json {study['replications']}"
        )
    out = json.loads(json.dumps(study))  # a deep copy of plain JSON
    for name, entry in out["variants"].items():
        played = sessions[sessions["variant"] == name]
        if sorted(int(r) for r in played["replication"].unique()) != seeds:
            raise ValueError(f"sessions.csv does not hold variant {name!r} in every replication")
        per_replication: dict[str, list[dict[str, Any]]] = {h: [] for h in HYPOTHESES}
        for seed in seeds:
            tests = hypothesis_tables(
                therapist[therapist["replication"] == seed], played[played["replication"] == seed]
            )
            for h in HYPOTHESES:
                per_replication[h].append(tests[h])
        entry["hypotheses"] = _summaries(per_replication)
    out["hypotheses"] = out["variants"][out["main_variant"]]["hypotheses"]
    out["tests_recomputed"] = {
        "from": ["therapist.csv", "sessions.csv"],
        "replications": len(seeds),
    }
    return out


def _json_safe(value: Any) -> Any:
    if isinstance(value, dict):
        return {k: _json_safe(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_json_safe(v) for v in value]
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def study_result(
    rows: pd.DataFrame,
    *,
    variants: Sequence[str],
    world: str,
    config: CaresserConfig,
    n_mci: int,
    n_mild_dementia: int,
    main_variant: str = "caresser",
    extra: Mapping[str, Any] | None = None,
) -> dict[str, Any]:
    """``study.json`` from the rows of N replications (:func:`replication_row`, one per row).

    Every measure becomes ``{mean, ci_low, ci_high, paper}`` over the replications (``paper``
    null where the paper gives none); every hypothesis :func:`caresser_gym.stats.
    summarise_hypothesis`'s summary with the paper's reported test; every variant other than
    ``frozen`` also has ``difference_from_frozen``, the paired difference of each measure
    (same people, same streams) with its interval; a variant with a ``baseline`` (``timing``:
    ``caresser``) has ``difference_from_baseline``, the same with the paired t-test's p-value.
    A study whose therapist waited (:func:`therapist_timing`) records his rule as
    ``therapist_timing``.

    Args:
        rows: one row per replication.
        variants: the variants the rows hold.
        world, config, n_mci, n_mild_dementia: the study's settings, recorded.
        main_variant: the variant whose measures and hypotheses are the top-level ones (the
            first variant when it is absent).
        extra: more top-level fields (the command, timings).
    """
    variants = list(variants)
    if rows.empty:
        raise ValueError("study_result needs at least one replication row")
    main = main_variant if main_variant in variants else variants[0]
    per_variant = {}
    for name in variants:
        prefix = f"{name}."
        names = [
            c[len(prefix) :]
            for c in rows.columns
            if c.startswith(prefix) and not c[len(prefix) :].startswith("H")
        ]
        entry: dict[str, Any] = {
            "description": VARIANTS[name].description,
            "measures": {
                m: _interval(rows[prefix + m], PAPER_MEASURES.get(m), measure_bounds(m))
                for m in names
            },
            "hypotheses": _hypotheses(rows, name),
        }
        baseline = VARIANTS[name].baseline
        if baseline is not None and baseline in variants:
            entry["baseline"] = baseline
            entry["difference_from_baseline"] = {
                m: _paired(rows[prefix + m], rows[f"{baseline}.{m}"], measure_bounds(m))
                for m in names
                if f"{baseline}.{m}" in rows
            }
        if name != "frozen" and "frozen" in variants:
            entry["difference_from_frozen"] = {
                m: {
                    k: v
                    for k, v in _interval(
                        rows[prefix + m] - rows[f"frozen.{m}"],
                        bounds=_difference_bounds(measure_bounds(m)),
                    ).items()
                    if k != "paper"
                }
                for m in names
                if f"frozen.{m}" in rows
            }
        per_variant[name] = entry
    result = {
        "format": STUDY_FORMAT,
        "replications": len(rows),
        "world": world,
        "patients": {"mci": int(n_mci), "mild_dementia": int(n_mild_dementia)},
        "config": config.to_dict(),
        "main_variant": main,
        "measures": per_variant[main]["measures"],
        "hypotheses": per_variant[main]["hypotheses"],
        "variants": per_variant,
        "world_config": {"factory": world}
        if is_plugin_world(world)
        else world_config(world).to_dict(),
        "not_simulated": not_simulated(world),
    }
    waits_by = therapist_timing([VARIANTS[v] for v in variants], config)
    if waits_by is not None:  # the therapist phase's therapist waited (the timing variant)
        result["therapist_timing"] = dataclasses.asdict(waits_by)
    return _json_safe(result | dict(extra or {}))


# --- tables for reports ------------------------------------------------------------------------


REPORT_MEASURES = (
    "therapist_mean_attempts",
    "robot_mean_attempts",
    "goal_mean_attempts",
    "therapist_sd",
    "robot_sd",
    "rating_S1",
    "rating_S3",
    "rating_S6",
    "agreement_S1",
    "agreement_S3",
    "agreement_S6",
    "agreement_change",
    "distance_S1",
    "distance_S6",
    "distance_change",
    "eq2_robot_27",
    "validation_rate",
    "share_help",
    "share_challenge",
)
"""The measures of the README's study table and the closing note (``caresser study --table``)."""


TIMING_MEASURES = (
    "wait_agreement",
    "wait_agreement_moves",
    "wait_agreement_model",
    "offers_seen",
    "offers_saved",
    "share_offers_saved",
    "robot_mean_attempts",
    "robot_sd",
    "rating_mean",
)
"""The measures of ``caresser study --table``'s timing table (a study with the ``timing``
variant; :mod:`caresser_gym.studies.waits`)."""


def _cell(entry: Mapping[str, Any] | None, digits: int) -> str:
    if entry is None or entry.get("mean") is None:
        return "-"
    mean = f"{entry['mean']:.{digits}f}"
    if entry.get("ci_low") is None:
        return mean
    cell = f"{mean} [{entry['ci_low']:.{digits}f}, {entry['ci_high']:.{digits}f}]"
    n = entry.get("n")  # absent in study.json files written before it was recorded
    if n is not None and n < stats.SMALL_SAMPLE:
        cell += f" (n = {n}: t-interval)"
    return cell


def _variant_source(studies: Sequence[Mapping[str, Any]], variant: str) -> Mapping[str, Any]:
    for study in studies:
        if variant in study["variants"]:
            return study["variants"][variant]
    raise ValueError(f"no study holds the variant {variant!r}")


def measure_table(
    studies: Sequence[Mapping[str, Any]],
    measures: Sequence[str],
    variants: Sequence[str],
    digits: int = 3,
) -> pd.DataFrame:
    """A report table of measures: ``measure``, ``paper``, then one column per variant with
    ``mean [ci_low, ci_high]``.

    Args:
        studies: ``study.json`` contents; each variant is taken from the first that holds it
            (studies of the same seeds and world share their people, so their variants are
            paired).
        measures: the measure names (rows).
        variants: the variants (columns).
        digits: decimals.
    """
    rows = []
    for name in measures:
        paper = None
        cells = {}
        for variant in variants:
            entry = _variant_source(studies, variant)["measures"].get(name)
            paper = paper if entry is None or paper is not None else entry.get("paper")
            cells[variant] = _cell(entry, digits)
        rows.append({"measure": name, "paper": "-" if paper is None else f"{paper:g}", **cells})
    return pd.DataFrame(rows)


def baseline_table(
    studies: Sequence[Mapping[str, Any]],
    measures: Sequence[str],
    variants: Sequence[str] | None = None,
    digits: int = 3,
) -> pd.DataFrame:
    """A report table of every variant paired with its baseline (``difference_from_baseline``,
    e.g. ``timing`` - ``caresser``): per measure and variant, the mean difference over
    replications [95% CI] and the paired t-test's p-value; empty if no variant has one.
    ``variants``: only the pairs whose variant and baseline are both among them (default:
    every pair)."""
    rows = []
    for study in studies:
        for name, entry in study["variants"].items():
            paired = entry.get("difference_from_baseline")
            shown = variants is None or {name, entry.get("baseline")} <= set(variants)
            if paired is None or not shown:
                continue
            for measure in measures:
                d = paired.get(measure)
                if d is None or d.get("mean") is None:
                    continue
                cell = f"{d['mean']:+.{digits}f}"
                if d.get("ci_low") is not None:
                    cell += f" [{d['ci_low']:+.{digits}f}, {d['ci_high']:+.{digits}f}]"
                p = d.get("p_value")
                rows.append(
                    {
                        "measure": measure,
                        "difference": f"{name} - {entry['baseline']}",
                        "mean [95% CI]": cell,
                        "p": "-" if p is None else f"{p:.3g}",
                    }
                )
    return pd.DataFrame(rows, columns=["measure", "difference", "mean [95% CI]", "p"])


_EXTRA_TESTS = (
    ("H3", "fraction_paired_significant", "paired t-test, therapist - robot attempts > 0"),
    ("H4", "fraction_equivalent", "paired TOST: equivalent within {margin:g} attempt(s)"),
    ("H4", "fraction_equivalent_unpaired", "unpaired TOST: equivalent within {margin:g}"),
    ("H5", "fraction_paired_significant", "paired t-test, therapist - robot SD > 0"),
)
"""The tests a report shows beside the paper's: (hypothesis, summary field, row label)."""


def hypothesis_table(studies: Sequence[Mapping[str, Any]], variants: Sequence[str]) -> pd.DataFrame:
    """A report table of the paper's tests: per hypothesis, the paper's statistic and, per
    variant, the fraction of replications in which the paper's direction is significant (H4:
    not significant) with the verdict; then the tests beside the paper's (the paired t-tests
    of H3 and H5, H4's paired and unpaired TOST), as fractions of replications, where the
    studies hold them ("-" in a study written before them)."""
    rows = []
    for hypothesis in HYPOTHESES:
        first = _variant_source(studies, variants[0])["hypotheses"][hypothesis]
        paper = first["paper"]
        row = {
            "hypothesis": hypothesis,
            "test (df)": f"{first['test']} ({first['df']})",
            "paper": f"{paper['statistic']:g} (df {paper['df']}), p {paper['p_value']}",
        }
        for variant in variants:
            h = _variant_source(studies, variant)["hypotheses"][hypothesis]
            row[variant] = f"{h['fraction_significant']:.2f} ({h['reproduced']})"
        rows.append(row)
    for hypothesis, field, label in _EXTRA_TESTS:
        found = [_variant_source(studies, v)["hypotheses"][hypothesis] for v in variants]
        if not any(field in h for h in found):
            continue
        margin = next((h["tost_margin"] for h in found if "tost_margin" in h), 1.0)
        row = {"hypothesis": hypothesis, "test (df)": label.format(margin=margin), "paper": "-"}
        for variant, h in zip(variants, found, strict=True):
            row[variant] = f"{h[field]:.2f}" if field in h else "-"
        rows.append(row)
    return pd.DataFrame(rows)


WORLD_MEASURES = (
    "agreement_change",
    "rating_change",
    "robot_mean_attempts",
    "robot_sd",
    "distance_change",
)
"""The measures of the variant x world table: what a variant changes, and what it costs."""


def world_table(
    studies: Sequence[Mapping[str, Any]],
    measures: Sequence[str] = WORLD_MEASURES,
    digits: int = 3,
) -> pd.DataFrame:
    """Every variant in every world: one row per (world, variant) with, per measure, its mean
    [95% CI] over replications and, for every variant but ``frozen``, the paired difference
    from ``frozen`` on the same people (``Δ mean [CI]``).

    Args:
        studies: ``study.json`` contents, one per world (each names its world and replications).
        measures: the study measures (columns).
        digits: decimals.

    Raises:
        ValueError: no study, or a measure a study does not have.
    """
    if not studies:
        raise ValueError("world_table needs at least one study")
    rows = []
    for study in studies:
        for name, entry in study["variants"].items():
            row = {"world": study["world"], "n": study["replications"], "variant": name}
            for measure in measures:
                if measure not in entry["measures"]:
                    raise ValueError(
                        f"the {study['world']} study's {name} has no measure {measure!r}"
                    )
                cell = _cell(entry["measures"][measure], digits)
                paired = entry.get("difference_from_frozen", {}).get(measure)
                if paired is not None and paired.get("mean") is not None:
                    cell += f"; Δ {paired['mean']:+.{digits}f} [{paired['ci_low']:+.{digits}f}, "
                    cell += f"{paired['ci_high']:+.{digits}f}]"
                row[measure] = cell
            rows.append(row)
    return pd.DataFrame(rows)


__all__ = [
    "DEFAULT_VARIANTS",
    "DEFAULT_WORLD",
    "HYPOTHESES",
    "REPORT_MEASURES",
    "STUDY_FORMAT",
    "STUDY_SESSIONS",
    "TIMING_MEASURES",
    "VARIANTS",
    "WORLDS",
    "WORLD_MEASURES",
    "ReplicationTables",
    "Variant",
    "baseline_table",
    "hypothesis_table",
    "measure_bounds",
    "measure_table",
    "not_simulated",
    "replication_row",
    "retest",
    "run_replication",
    "study_result",
    "therapist_timing",
    "variants_named",
    "world_table",
]
