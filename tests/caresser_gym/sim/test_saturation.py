"""Tests of the tracker's saturation (caresser_gym.sim.saturation) against a slow reference."""

import numpy as np
import pytest

from caresser_gym.sim.goal import Tracker
from caresser_gym.sim.saturation import Saturation, tracker_saturation


def reference_saturation(scores, levels, target, threshold, n_levels, min_share, patience):
    """The rule written out session by session with plain ifs."""
    states = []
    for score, given in zip(scores, levels, strict=True):
        state = "none"
        if score < target - threshold and len(given):
            if sum(1 for g in given if g == 0) / len(given) >= min_share:
                state = "too_easy"
        elif score > target + threshold and len(given):
            if sum(1 for g in given if g == n_levels - 1) / len(given) >= min_share:
                state = "too_hard"
        states.append(state)
    last = states[-1]
    if last == "none":
        return "none"
    run = 0
    for state in reversed(states):
        if state != last:
            break
        run += 1
    return last if run >= patience else "none"


def test_saturation_matches_the_reference_on_random_histories():
    rng = np.random.default_rng(0)
    for _ in range(400):
        n_levels = int(rng.integers(2, 5))
        sessions = int(rng.integers(1, 5))
        scores = rng.integers(5, 16, size=sessions).tolist()
        # levels bunched at the ends so that every branch is taken
        levels = [
            rng.choice([0, n_levels - 1, 1], size=int(rng.integers(5, 12)), p=[0.45, 0.45, 0.1])
            for _ in range(sessions)
        ]
        target, threshold = float(rng.uniform(7, 13)), float(rng.choice([0.0, 1.0, 2.0]))
        min_share, patience = float(rng.choice([0.5, 0.8, 1.0])), int(rng.integers(1, 3))
        got = tracker_saturation(
            scores,
            levels,
            target=target,
            threshold=threshold,
            n_levels=n_levels,
            min_share=min_share,
            patience=patience,
        )
        expected = reference_saturation(
            scores, levels, target, threshold, n_levels, min_share, patience
        )
        assert got.state.value == expected


def test_no_help_and_still_better_than_expected_is_too_easy():
    report = tracker_saturation([6], [np.zeros(6, int)], target=10.0, threshold=1.0, n_levels=7)
    assert report.state is Saturation.TOO_EASY and report.saturated
    assert report.mode is Tracker.CHALLENGE
    assert report.extreme_share == 1.0 and report.sessions == 1
    assert "too easy" in report.message and "lev_0" in report.message


def test_the_most_help_and_still_worse_than_expected_is_too_hard():
    levels = np.array([6, 6, 6, 6, 6, 6, 6, 6, 6, 6, 6, 3])
    report = tracker_saturation([12 + 3], [levels], target=10.0, threshold=1.0, n_levels=7)
    assert report.state is Saturation.TOO_HARD
    assert report.mode is Tracker.HELP
    assert report.extreme_share == pytest.approx(11 / 12)


def test_better_than_expected_with_help_left_to_withdraw_is_not_saturated():
    report = tracker_saturation(
        [6], [np.array([2, 2, 0, 1, 3, 0])], target=10.0, threshold=1.0, n_levels=7
    )
    assert report.state is Saturation.NONE and report.mode is Tracker.CHALLENGE
    assert "not saturated" in report.message


def test_patience_needs_sessions_in_a_row_in_one_direction():
    easy = np.zeros(6, int)
    kw = {"target": 10.0, "threshold": 1.0, "n_levels": 7, "patience": 2}
    assert tracker_saturation([6], [easy], **kw).state is Saturation.NONE
    assert tracker_saturation([6, 6], [easy, easy], **kw).state is Saturation.TOO_EASY
    assert tracker_saturation([10, 6], [easy, easy], **kw).state is Saturation.NONE
    assert "not yet saturated" in tracker_saturation([6], [easy], **kw).message


@pytest.mark.parametrize(
    ("kwargs", "error", "match"),
    [
        ({"scores": []}, ValueError, "at least one session"),
        ({"levels": []}, ValueError, "one array per session"),
        ({"levels": [np.array([7])]}, ValueError, "levels of session 1 must lie in 0..6"),
        ({"min_share": 0.0}, ValueError, "min_share"),
        ({"patience": 0}, ValueError, "patience"),
        ({"threshold": -1.0}, ValueError, "threshold"),
    ],
)
def test_bad_input_is_named(kwargs, error, match):
    args = {"scores": [6], "levels": [np.zeros(6, int)], "target": 10.0, "threshold": 1.0}
    args |= {"n_levels": 7} | kwargs
    with pytest.raises(error, match=match):
        tracker_saturation(args.pop("scores"), args.pop("levels"), **args)
