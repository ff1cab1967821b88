"""Tests of caresser_gym.task.mdp: the state layout, the exact transition model and the rewards.

The references are written here: the state index as the docstring's formula over nested
loops, the exercise rules as plain if / else (``references.reference_move``), and the
transition model built by a slow loop over tokens, attempt and outcome with pgmpy's variable
elimination answering ``P(PA | TAB, ES, ATT)`` (and, separately, with the compiled table).
"""

from __future__ import annotations

import dataclasses
import itertools

import numpy as np
import pytest
from references import (
    ES_OF_TOKENS,
    OUTCOME_OF_PA,
    live_states,
    random_networks,
    reachable_states,
    reference_move,
    state_index,
    value_iteration,
)

from caresser_gym.bn.inference import patient_outcome_table
from caresser_gym.patients.profile import default_patient
from caresser_gym.task.exercise import ES_NAMES, PA_NAMES, attempt_names, level_names
from caresser_gym.task.mdp import (
    ExerciseMDP,
    RewardWeights,
    StateLayout,
    expected_reward,
    outcome_probabilities,
    reward_table,
    sampling_cdf,
    transition_matrix,
)


@pytest.fixture(scope="module")
def default_mdp() -> ExerciseMDP:
    return ExerciseMDP.from_outcome_table(patient_outcome_table(default_patient().patient))


# --- state layout ---------------------------------------------------------------------------


def test_layout_has_60_live_states_and_a_terminal_one_for_four_attempts():
    layout = StateLayout()
    assert layout.max_attempts == 4
    assert (layout.n_live, layout.n_states, layout.terminal) == (60, 61, 60)
    assert layout.initial == 0
    assert layout.horizon == 20
    assert layout.n_paper_states == 37  # the paper's 36 live states + terminal


@pytest.mark.parametrize("k", [1, 2, 3, 4, 6])
def test_layout_sizes_follow_the_attempt_limit(k):
    layout = StateLayout(k)
    assert layout.n_states == 15 * k + 1
    assert layout.terminal == 15 * k
    assert layout.horizon == 5 * k
    assert layout.n_paper_states == 9 * k + 1
    for name in ("tokens", "attempt", "previous", "es", "paper_index"):
        assert getattr(layout, name).shape == (layout.n_states,)


@pytest.mark.parametrize("k", [1, 3, 4])
def test_encode_and_decoded_arrays_match_the_documented_formula(k):
    layout = StateLayout(k)
    for index, tokens, attempt, previous in live_states(k):
        assert layout.encode(tokens, attempt, previous) == index
        assert layout.tokens[index] == tokens
        assert layout.attempt[index] == attempt
        assert layout.previous[index] == previous
        assert layout.es[index] == ES_OF_TOKENS[tokens]
    terminal = layout.terminal
    assert (layout.tokens[terminal], layout.attempt[terminal], layout.previous[terminal]) == (
        5,
        1,
        0,
    )
    assert layout.es[terminal] == 2


def test_encode_is_vectorised():
    layout = StateLayout()
    got = layout.encode(np.array([0, 2, 4]), np.array([1, 3, 4]), np.array([0, 2, 1]))
    np.testing.assert_array_equal(got, [0, 32, 58])


def test_paper_index_maps_to_the_36_plus_1_layout():
    layout = StateLayout()
    for index, tokens, attempt, previous in live_states():
        es = ES_OF_TOKENS[tokens]
        assert layout.paper_index[index] == (es * 4 + attempt - 1) * 3 + previous
    assert layout.paper_index[layout.terminal] == 36
    assert sorted(set(layout.paper_index.tolist())) == list(range(37))


def test_worked_example_32_decodes_as_documented():
    # Env docstring: two tokens placed, third attempt after a timeout: (2 * 4 + 2) * 3 + 2 = 32.
    layout = StateLayout()
    assert layout.encode(2, 3, 2) == 32
    assert layout.describe(32) == {
        "terminal": False,
        "tokens_placed": 2,
        "exercise_state": "middle",
        "attempt": 3,
        "previous_outcome": "timeout",
        "paper_state": (1 * 4 + 2) * 3 + 2,
    }


def test_describe_marks_the_terminal_state():
    layout = StateLayout()
    info = layout.describe(layout.terminal)
    assert info["terminal"] is True
    assert info["tokens_placed"] == 5
    assert info["paper_state"] == 36


@pytest.mark.parametrize("state", [-1, 61, 100])
def test_describe_rejects_a_state_out_of_range(state):
    with pytest.raises(ValueError, match=r"state must be in 0\.\.60"):
        StateLayout().describe(state)


def test_layout_rejects_a_bad_attempt_limit():
    with pytest.raises(ValueError, match="max_attempts must be at least 1, got 0"):
        StateLayout(0)
    with pytest.raises(TypeError, match="max_attempts must be an int"):
        StateLayout(2.0)


@pytest.mark.parametrize("k", [1, 2, 4])
def test_next_state_and_therapist_placement_follow_the_rules(k):
    layout = StateLayout(k)
    for index, tokens, attempt, _ in live_states(k):
        for pa in range(7):
            nxt, placed = reference_move(tokens, attempt, pa, k)
            assert layout.next_state[index, pa] == nxt, (index, pa)
            assert layout.therapist_placed[index, pa] == placed, (index, pa)
    assert np.all(layout.next_state[layout.terminal] == layout.terminal)
    assert not layout.therapist_placed[layout.terminal].any()


def test_next_state_table_is_read_only():
    with pytest.raises(ValueError, match="read-only"):
        StateLayout().next_state[0, 0] = 5


def test_paper_state_is_not_markov_but_the_token_state_is(default_mdp):
    # The mdp docstring's reason for carrying the token count: from the paper's state
    # (beginning, attempt 1, correct) a correct move stays in "beginning" with no token placed
    # yet, but moves to "middle" with one token placed. Both token states share a paper state
    # and lead to different paper states.
    layout = default_mdp.layout
    zero, one = layout.encode(0, 1, 0), layout.encode(1, 1, 0)
    assert layout.paper_index[zero] == layout.paper_index[one]
    after_zero = layout.es[layout.next_state[zero, 0]]
    after_one = layout.es[layout.next_state[one, 0]]
    assert (ES_NAMES[after_zero], ES_NAMES[after_one]) == ("beginning", "middle")


# --- sampling -------------------------------------------------------------------------------


def test_sampling_cdf_ends_exactly_at_one():
    probs = np.full(10, 0.1)
    assert np.cumsum(probs)[-1] < 1.0  # the rounding the original sampler tripped on
    cdf = sampling_cdf(probs)
    assert cdf[-1] == 1.0
    u = np.nextafter(1.0, 0.0)  # the largest uniform in [0, 1)
    assert int((u >= cdf).sum()) == 9


def test_sampling_cdf_never_picks_a_zero_probability_category():
    cdf = sampling_cdf(np.array([[0.25, 0.75, 0.0], [0.0, 1.0, 0.0]]))
    u = np.array([np.nextafter(1.0, 0.0), 0.0, 0.5])
    picks = (u[:, None, None] >= cdf[None]).sum(axis=-1)  # (3 uniforms, 2 rows)
    # Row 1 has only category 1: even u = 0 (leading zero) and u -> 1 (trailing zero) pick it.
    np.testing.assert_array_equal(picks, [[1, 1], [0, 1], [1, 1]])


# --- the exact model ------------------------------------------------------------------------


def test_outcome_probabilities_index_the_table_by_exercise_state_and_attempt(default_mdp):
    table = patient_outcome_table(default_patient().patient)  # (L, 3, K, 7)
    probs = default_mdp.outcome_probs
    assert probs.shape == (61, 7, 7)
    for index, tokens, attempt, _ in live_states():
        for level in range(7):
            np.testing.assert_array_equal(
                probs[index, level], table[level, ES_OF_TOKENS[tokens], attempt - 1]
            )
    np.testing.assert_array_equal(probs[60, :, 0], 1.0)
    np.testing.assert_allclose(probs.sum(axis=-1), 1.0, atol=1e-12)


def test_outcome_probabilities_reject_a_table_with_another_attempt_limit():
    table = np.full((7, 3, 3, 7), 1 / 7)
    with pytest.raises(ValueError, match="outcome table has K=3 attempts, the layout has 4"):
        outcome_probabilities(StateLayout(4), table)


def reference_transition_by_loop(query, n_levels: int, max_attempts: int) -> np.ndarray:
    """T[s, a, s'] by a slow loop over tokens, attempt, previous outcome, level and PA.

    ``query(level, es, attempt)`` returns the (7,) P(PA | TAB, ES, ATT).
    """
    n_states = 15 * max_attempts + 1
    terminal = n_states - 1
    transition = np.zeros((n_states, n_levels, n_states))
    for tokens in range(5):
        for attempt in range(1, max_attempts + 1):
            for previous in range(3):
                s = state_index(tokens, attempt, previous, max_attempts)
                for level in range(n_levels):
                    p_pa = query(level, ES_OF_TOKENS[tokens], attempt)
                    for pa in range(7):
                        nxt, _ = reference_move(tokens, attempt, pa, max_attempts)
                        transition[s, level, nxt] += p_pa[pa]
    transition[terminal, :, terminal] = 1.0
    return transition


def pgmpy_query(model):
    """P(PA | TAB, ES, ATT) answered by pgmpy's variable elimination on the patient network."""
    from pgmpy.inference import VariableElimination

    from caresser_gym.bn.network import patient_network

    network = patient_network(model)
    inference = VariableElimination(network)
    levels, attempts = level_names(model.n_levels), attempt_names(model.max_attempts)

    def query(level: int, es: int, attempt: int) -> np.ndarray:
        factor = inference.query(
            ["PA"],
            evidence={"TAB": levels[level], "ES": ES_NAMES[es], "ATT": attempts[attempt - 1]},
            show_progress=False,
        )
        names = factor.state_names["PA"]
        return np.array([factor.values[names.index(pa)] for pa in PA_NAMES])

    return query


@pytest.mark.parametrize("source", ["default", "random-L3-K2"])
def test_transition_matrix_equals_the_rules_with_pgmpy_inference(source):
    if source == "default":
        model = default_patient().patient
    else:
        model, _ = random_networks(5, n_levels=3, max_attempts=2)
    mdp = ExerciseMDP.from_outcome_table(patient_outcome_table(model))
    reference = reference_transition_by_loop(pgmpy_query(model), model.n_levels, model.max_attempts)
    np.testing.assert_array_equal(mdp.transition_matrix > 0, reference > 0)
    np.testing.assert_allclose(mdp.transition_matrix, reference, rtol=0, atol=1e-12)


@pytest.mark.parametrize("seed", [0, 1])
def test_transition_matrix_equals_the_rules_with_the_compiled_table_exactly(seed):
    model, _ = random_networks(seed)
    table = patient_outcome_table(model)
    reference = reference_transition_by_loop(lambda lev, es, att: table[lev, es, att - 1], 7, 4)
    mdp = ExerciseMDP.from_outcome_table(table)
    np.testing.assert_array_equal(mdp.transition_matrix, reference)


def test_transition_rows_are_distributions_and_the_terminal_state_absorbs(default_mdp):
    transition = default_mdp.transition_matrix
    assert transition.shape == (61, 7, 61)
    assert np.all(transition >= 0)
    np.testing.assert_allclose(transition.sum(axis=-1), 1.0, atol=1e-12)
    np.testing.assert_array_equal(transition[60], np.eye(61)[[60] * 7])
    # A move leads to at most three states: the next token, or a retry after wrong / timeout.
    assert (transition[:60] > 0).sum(axis=-1).max() <= 3


def test_every_exercise_ends_within_the_horizon_and_the_horizon_is_tight(default_mdp):
    transition = default_mdp.transition_matrix
    support = (transition > 0).any(axis=1)  # (S, S) reachable in one move under some level
    support[60, 60] = False
    # Longest path (in moves) from each state to the terminal state over the support graph.
    longest = {60: 0}

    def depth(s: int) -> int:
        if s not in longest:
            longest[s] = 1 + max(depth(int(n)) for n in np.flatnonzero(support[s]))
        return longest[s]

    assert depth(default_mdp.layout.initial) == default_mdp.horizon == 20


def test_transition_matrix_function_matches_the_model_attribute(default_mdp):
    np.testing.assert_array_equal(
        transition_matrix(default_mdp.layout, default_mdp.outcome_probs),
        default_mdp.transition_matrix,
    )


def test_initial_state_dist_is_a_point_mass_on_state_zero(default_mdp):
    np.testing.assert_array_equal(default_mdp.initial_state_dist, np.eye(61)[0])


def test_model_cdf_is_the_cumulative_outcome_distribution(default_mdp):
    cdf = default_mdp.cdf
    np.testing.assert_allclose(
        np.diff(cdf, axis=-1, prepend=0.0), default_mdp.outcome_probs, atol=1e-12
    )
    assert np.all(cdf[..., -1] == 1.0)


def test_model_attributes(default_mdp):
    assert (default_mdp.n_states, default_mdp.n_actions, default_mdp.horizon) == (61, 7, 20)


# --- rewards --------------------------------------------------------------------------------


def hand_reward(
    tokens: int, attempt: int, level: int, pa: int, n_levels: int, w: RewardWeights
) -> float:
    outcome = OUTCOME_OF_PA[pa]
    r = {0: w.correct, 1: w.wrong, 2: w.timeout}[outcome]
    if outcome != 0 and attempt == 4:
        r += w.attempt_limit
    return r - w.assistance * level / (n_levels - 1)


@pytest.mark.parametrize("n_levels", [2, 7])
def test_default_reward_table_matches_a_hand_count(n_levels):
    w = RewardWeights()
    table = w.table(StateLayout(), n_levels)
    assert table.shape == (61, n_levels, 7)
    for index, tokens, attempt, _ in live_states():
        for level, pa in itertools.product(range(n_levels), range(7)):
            assert table[index, level, pa] == pytest.approx(
                hand_reward(tokens, attempt, level, pa, n_levels, w)
            )
    assert np.all(table[60] == 0.0)


def test_default_reward_numbers_are_the_documented_ones():
    # RewardWeights docstring and env docstring: +1, -0.25, -0.5, -1 and 0.6 for full assistance.
    assert dataclasses.asdict(RewardWeights()) == {
        "correct": 1.0,
        "wrong": -0.25,
        "timeout": -0.5,
        "attempt_limit": -1.0,
        "assistance": 0.6,
    }


def test_worked_rewards_of_the_docstring():
    table = RewardWeights().table(StateLayout(), 7)
    # Full assistance, correct: 1 - 0.6; the fourth failure: wrong -0.25 plus the limit -1.
    assert table[state_index(0, 1, 0), 6, 0] == pytest.approx(0.4)
    assert table[state_index(3, 4, 1), 0, 3] == pytest.approx(-1.25)
    assert table[state_index(3, 4, 1), 0, 6] == pytest.approx(-1.5)
    assert table[state_index(3, 2, 1), 3, 6] == pytest.approx(-0.5 - 0.3)


def test_custom_reward_weights_are_used():
    table = reward_table(RewardWeights(correct=2.0, assistance=0.0), StateLayout(), 3)
    assert table[0, 2, 0] == 2.0
    assert table[0, 2, 3] == -0.25


def test_reward_table_rejects_too_few_levels():
    with pytest.raises(ValueError, match=r"n_levels \(L\) must be at least 2, got 1"):
        RewardWeights().table(StateLayout(), 1)


def test_user_reward_table_pays_r_s_a_whatever_the_patient_does():
    user = np.arange(61 * 7, dtype=float).reshape(61, 7)
    table = reward_table(user, StateLayout(), 7)
    assert table.shape == (61, 7, 7)
    np.testing.assert_array_equal(table, np.repeat(user[:, :, None], 7, axis=2))


def test_none_reward_is_the_default_weights():
    np.testing.assert_array_equal(
        reward_table(None, StateLayout(), 7), RewardWeights().table(StateLayout(), 7)
    )


@pytest.mark.parametrize(
    ("reward", "message"),
    [
        (
            np.zeros((36, 7)),
            r"reward table must have shape \(n_states, n_levels\) = \(61, 7\), got \(36, 7\)",
        ),
        (np.zeros((61, 6)), r"got \(61, 6\)"),
        (np.zeros(61 * 7), r"got \(427,\)"),
        (np.full((61, 7), np.nan), "reward table must be finite, got NaN or infinite entries"),
        (np.where(np.eye(61, 7) > 0, np.inf, 0.0), "reward table must be finite"),
        ("high", "reward must be None, a RewardWeights or an \\(S, A\\) array, got str"),
        ({"a": 1}, "reward must be None, a RewardWeights or an \\(S, A\\) array, got dict"),
    ],
)
def test_reward_table_rejects_bad_tables(reward, message):
    with pytest.raises(ValueError, match=message):
        reward_table(reward, StateLayout(), 7)


def test_expected_reward_sums_over_patient_actions(default_mdp):
    s, a = state_index(2, 3, 2), 4
    by_hand = sum(
        default_mdp.outcome_probs[s, a, pa] * default_mdp.move_reward[s, a, pa] for pa in range(7)
    )
    assert default_mdp.reward_matrix[s, a] == pytest.approx(by_hand)
    np.testing.assert_array_equal(
        expected_reward(default_mdp.outcome_probs, default_mdp.move_reward),
        default_mdp.reward_matrix,
    )
    assert default_mdp.reward_matrix.shape == (61, 7)
    assert np.all(default_mdp.reward_matrix[60] == 0.0)


# --- the default reward's optimal policy ----------------------------------------------------


@pytest.fixture(scope="module")
def optimal_policy(default_mdp) -> np.ndarray:
    _, q, sweeps = value_iteration(default_mdp.transition_matrix, default_mdp.reward_matrix)
    assert sweeps <= default_mdp.horizon + 2  # exact after horizon + 1 backups on the DAG
    return q.argmax(axis=1)


def test_default_reward_optimal_policy_uses_several_levels(optimal_policy):
    levels = set(optimal_policy[reachable_states()].tolist())
    assert len(levels) >= 2, levels


def test_default_reward_optimal_policy_neither_always_offers_the_token_nor_never_helps(
    optimal_policy,
):
    levels = optimal_policy[reachable_states()]
    assert not np.all(levels == 6)
    assert not np.all(levels == 0)


def test_default_reward_optimal_policy_helps_most_at_the_last_attempt(optimal_policy):
    # The attempt limit's penalty makes the last attempt on a token the costliest to fail, so
    # the optimal policy gives at least as much help there as at the attempt before (the
    # RewardWeights docstring's claim), and strictly more for some token.
    reachable = set(reachable_states())
    raised = False

    def levels(tokens, attempt):
        return {
            int(optimal_policy[s])
            for p in range(3)
            if (s := state_index(tokens, attempt, p)) in reachable
        }

    for tokens in range(5):
        assert max(levels(tokens, 3)) <= min(levels(tokens, 4)), tokens
        raised |= max(levels(tokens, 3)) < min(levels(tokens, 4))
    assert raised
