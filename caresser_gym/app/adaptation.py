"""Exercise adaptation in the session app: the proposal the therapist sees before a robot
session, and the exercise he chooses (issue 28; the decision is
:mod:`caresser_gym.loop.adaptation`'s, made when the robot learnt from the last session).

Before every robot session of a run with exercise adaptation the therapist's page shows the
exercise proposed for it, why (the tracker's saturation, the target m_s and each candidate's
predicted attempts), and a choice of the eight exercises and three digit pools, set to the
proposal: he starts the session with it (accepts) or with another (overrides). The session's
board is dealt for the chosen exercise; its log records it (the ``exercise`` and ``digits``
columns) and so does its step's ``played.json``, beside the proposal in the step before.
"""

from __future__ import annotations

from typing import Any

from caresser_gym.app import core
from caresser_gym.app.assistance import rule_text


def exercise_view(run: Any) -> dict[str, Any] | None:
    """What the therapist's page shows of the next robot session's exercise (None: the run does
    not adapt the exercise, or has no patient yet).

    Returns:
        ``proposal``: the last step's :class:`~caresser_gym.loop.adaptation.ExerciseProposal`
        as recorded (None before the first robot session); ``proposed``: the exercise the next
        session plays unless the therapist chooses another (the proposal's, else the
        patient's own); ``own``: the questionnaire's; ``rules``: the eight exercises in order of
        difficulty with their text; ``digits``: the digit pools.
    """
    q = run.questionnaire()
    if run.config.adaptation is None or q is None:
        return None
    own = {"rule": q.rule, "digits": q.digits}
    done = run.completed()
    proposal = run.learned(done).get("adaptation") if done >= 1 else None
    return {
        "proposal": proposal,
        "proposed": own if proposal is None else proposal["proposed"],
        "own": own,
        "rules": [{"rule": r, "text": rule_text(r)} for r in core.EXERCISES],
        "digits": sorted(core.DIGIT_POOLS),
    }


def chosen_exercise(run: Any, kind: str, choice: Any) -> core.ExerciseChoice | None:
    """The exercise a session starts with: for a robot session of an adapting run, the
    therapist's ``choice`` (``{"rule": ..., "digits": ...}``) or, when he sends none, the
    proposal; None otherwise (the questionnaire's exercise).

    Raises:
        ValueError: a choice for a therapist session or a run that does not adapt, or a bad
            rule or digits (named).
    """
    if choice is not None and (kind != "robot" or run.config.adaptation is None):
        raise ValueError(
            "exercise: only a robot session of a run with exercise adaptation (caresser app "
            "--adapt-exercise) chooses its exercise"
        )
    view = exercise_view(run) if kind == "robot" else None
    if view is None:
        return None
    if choice is None:
        choice = view["proposed"]
    if not isinstance(choice, dict) or set(choice) != {"rule", "digits"}:
        raise ValueError(f"exercise must be {{'rule': ..., 'digits': ...}}, got {choice!r}")
    return core.exercise_choice(choice["rule"], choice["digits"])
