"""Property-based tests of irl's public boundary: any input gives a valid, finite result or a
ValueError / TypeError that names the field, never another exception and never a NaN."""

from __future__ import annotations

import warnings

import jax
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

import irl

pytestmark = pytest.mark.usefixtures("float64")

FUZZ = settings(
    max_examples=40,
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture],
)
ANY_FLOAT = st.floats(allow_nan=True, allow_infinity=True, width=64)
PROBABILITY = st.one_of(st.floats(0, 1), ANY_FLOAT)


def _fields_named(error: Exception, fields: tuple[str, ...]) -> bool:
    return any(field in str(error) for field in fields)


def _finite(tree) -> bool:
    return all(np.all(np.isfinite(np.asarray(leaf))) for leaf in jax.tree.leaves(tree))


def _mdp(horizon=3, discount=1.0):
    transition = np.full((4, 2, 4), 0.25)
    transition[1, 1] = [0.0, 0.0, 1.0, 0.0]
    return irl.TabularMDP(
        transition, [0.5, 0.5, 0.0, 0.0], horizon=horizon, discount=discount, absorbing=[3]
    )


@FUZZ
@given(
    transition=hnp.arrays(
        np.float64,
        st.tuples(st.integers(1, 3), st.integers(1, 2), st.integers(1, 3)),
        elements=PROBABILITY,
    ),
    initial=hnp.arrays(np.float64, st.integers(1, 3), elements=PROBABILITY),
    horizon=st.one_of(st.none(), st.integers(-1, 4)),
    discount=ANY_FLOAT,
)
def test_any_mdp_is_valid_or_names_the_bad_field(transition, initial, horizon, discount):
    try:
        mdp = irl.TabularMDP(transition, initial, horizon=horizon, discount=discount)
    except (ValueError, TypeError) as error:
        assert _fields_named(error, ("transition", "initial", "horizon", "discount")), error
        return
    assert _finite((mdp.transition, mdp.initial, mdp.discount))
    np.testing.assert_allclose(np.asarray(mdp.transition).sum(-1), 1.0, atol=1e-6)


@FUZZ
@given(
    reward=hnp.arrays(
        np.float64, st.sampled_from([(4,), (4, 2), (4, 2, 4), (3, 2)]), elements=ANY_FLOAT
    ),
    discounted=st.booleans(),
    hard=st.booleans(),
)
def test_any_reward_plans_finitely_or_names_the_reward(reward, discounted, hard):
    mdp = _mdp(horizon=None, discount=0.9) if discounted else _mdp()
    planner = irl.value_iteration if hard else irl.soft_value_iteration
    try:
        plan = planner(mdp, reward)
    except ValueError as error:
        assert _fields_named(error, ("reward",)), error
        return
    assert _finite(plan)
    np.testing.assert_allclose(np.asarray(plan.policy).sum(-1), 1.0, atol=1e-9)


@FUZZ
@given(
    policy=hnp.arrays(
        np.float64, st.sampled_from([(3, 4, 2), (4, 2), (2, 4, 2)]), elements=ANY_FLOAT
    )
)
def test_any_policy_gives_a_finite_occupancy_or_names_the_policy(policy):
    try:
        occupancy = irl.occupancy_measures(_mdp(), policy)
    except ValueError as error:
        assert _fields_named(error, ("policy",)), error
        return
    assert _finite(occupancy)
    assert float(np.asarray(occupancy.state_action).sum()) == pytest.approx(3.0, abs=1e-5)


@FUZZ
@given(
    features=hnp.arrays(np.float64, (4, 2, 2), elements=st.one_of(st.floats(-1e3, 1e3), ANY_FLOAT)),
    states=hnp.arrays(np.int64, (2, 3), elements=st.integers(-2, 5)),
    actions=hnp.arrays(np.int64, (2, 3), elements=st.integers(-1, 2)),
    mask=hnp.arrays(np.bool_, (2, 3)),
)
def test_any_mce_irl_input_gives_a_finite_result_or_names_the_field(
    features, states, actions, mask
):
    demos = irl.Demonstrations(states, actions, mask)
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", irl.ConvergenceWarning)
            result = irl.mce_irl(_mdp(), features, demos, max_iterations=20)
    except (ValueError, TypeError) as error:
        assert _fields_named(error, ("features", "demonstrations")), error
        return
    assert _finite((result.theta, result.reward, result.policy, result.loss, result.feature_gap))
