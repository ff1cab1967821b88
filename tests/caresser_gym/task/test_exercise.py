"""Tests of caresser_gym.task.exercise: sorting rules, boards, dynamics and the Exercise game.

Expected solutions are written out by hand; the property tests compare the module with slow,
obvious reference implementations written below (selection by pairwise comparison, digit
sums by repeated division, the attempt rules as plain if / else).
"""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from references import PA_STATES

from caresser_gym.task.exercise import (
    DEFAULT_MAX_ATTEMPTS,
    DEFAULT_N_LEVELS,
    DEFAULT_TIMEOUT,
    DIGIT_POOLS,
    ES_NAMES,
    PA_NAMES,
    PA_TO_OUTCOME,
    SORTING_RULES,
    AssistanceLevel,
    Board,
    Exercise,
    ExerciseState,
    Outcome,
    PatientAction,
    advance,
    attempt_names,
    digit_sum,
    exercise_state,
    generate_board,
    get_rule,
    is_unambiguous,
    level_names,
    patient_action,
    validate_digits,
    validate_max_attempts,
    validate_n_levels,
)

# --- slow, obvious references ---------------------------------------------------------------


def reference_digit_sum(n: int) -> int:
    total = 0
    while n:
        total, n = total + n % 10, n // 10
    return total


def reference_key(rule: str, n: int) -> int:
    return reference_digit_sum(n) if "_sum_" in rule else n


def reference_qualifies(rule: str, n: int) -> bool:
    if rule.endswith("_odd"):
        return n % 2 == 1
    if rule.endswith("_even"):
        return n % 2 == 0
    return True


def reference_precedes(rule: str, a: int, b: int) -> bool:
    """True when token a comes before token b: by the key, ties by the number, same direction."""
    descending = "descending" in rule
    ka, kb = reference_key(rule, a), reference_key(rule, b)
    if ka != kb:
        return ka > kb if descending else ka < kb
    return a > b if descending else a < b


def reference_order(rule: str, numbers) -> list[int]:
    """Selection: repeatedly take the qualifying token that precedes every other one left."""
    left = [int(n) for n in numbers if reference_qualifies(rule, int(n))]
    out = []
    while left:
        best = left[0]
        for n in left[1:]:
            if reference_precedes(rule, n, best):
                best = n
        out.append(best)
        left.remove(best)
    return out


def reference_unambiguous(rule: str, numbers) -> bool:
    ordered = reference_order(rule, numbers)
    if len(ordered) < 5:
        return False
    head = ordered[:6]
    return all(
        reference_key(rule, a) != reference_key(rule, b) for a, b in itertools.combinations(head, 2)
    )


def reference_advance(tokens: int, attempt: int, outcome: int, max_attempts: int):
    """(tokens_placed, attempt, therapist_placed, done) after one move, as in Sect. 3."""
    if outcome == Outcome.CORRECT:
        return tokens + 1, 1, False, tokens + 1 == 5
    if attempt == max_attempts:  # the last allowed failure: the therapist places the token
        return tokens + 1, 1, True, tokens + 1 == 5
    return tokens, attempt + 1, False, False


# --- hand-checked boards --------------------------------------------------------------------

BOARD_3_DIGITS = [
    [512, 347, 908, 123, 661],
    [275, 834, 419, 756, 190],
    [603, 382, 947, 228, 571],
]
# sorted: 123 190 228 275 347 382 419 512 571 603 661 756 834 908 947
# odd:    123 275 347 419 571 603 661 947       even: 190 228 382 512 756 834 908
# digit sums: 123:6 512:8 603:9 190:10 228:12 {382 571 661}:13 {275 347 419}:14 834:15
#             908:17 756:18 947:20
BOARD_3_SOLUTIONS = {
    "sort_ascending": [123, 190, 228, 275, 347],
    "sort_descending": [947, 908, 834, 756, 661],
    "sort_ascending_odd": [123, 275, 347, 419, 571],
    "sort_ascending_even": [190, 228, 382, 512, 756],
    "sort_descending_odd": [947, 661, 603, 571, 419],
    "sort_descending_even": [908, 834, 756, 512, 382],
    "sort_sum_ascending": [123, 512, 603, 190, 228],  # sums 6 8 9 10 12, next 13: no tie
    # sums 20 18 17 15, then 14 for 419 347 275: the tie picks 419 (descending by number)
    "sort_sum_descending": [947, 756, 908, 834, 419],
}

BOARD_2_DIGITS = [
    [7, 42, 99, 13, 56],
    [88, 21, 64, 35, 70],
    [19, 3, 50, 81, 26],
]
# sorted: 3 7 13 19 21 26 35 42 50 56 64 70 81 88 99
# digit sums: {3 21}:3 13:4 50:5 42:6 {7 70}:7 {26 35}:8 81:9 {19 64}:10 56:11 88:16 99:18
BOARD_2_SOLUTIONS = {
    "sort_ascending": [3, 7, 13, 19, 21],
    "sort_descending": [99, 88, 81, 70, 64],
    "sort_ascending_odd": [3, 7, 13, 19, 21],
    "sort_ascending_even": [26, 42, 50, 56, 64],
    "sort_descending_odd": [99, 81, 35, 21, 19],
    "sort_descending_even": [88, 70, 64, 56, 50],
    "sort_sum_ascending": [3, 21, 13, 50, 42],  # 3 and 21 tie on 3: ascending by number
    "sort_sum_descending": [99, 88, 56, 64, 19],  # 64 and 19 tie on 10: descending by number
}

BOARD_4_DIGITS = [
    [1999, 1005, 1234, 1870, 1111],
    [1503, 1098, 1456, 1620, 1307],
    [1789, 1042, 1361, 1900, 1218],
]
# sorted: 1005 1042 1098 1111 1218 1234 1307 1361 1456 1503 1620 1789 1870 1900 1999
# digit sums: 1111:4 1005:6 1042:7 {1503 1620}:9 {1234 1900}:10 {1307 1361}:11 1218:12
#             {1456 1870}:16 1098:18 1789:25 1999:28
BOARD_4_SOLUTIONS = {
    "sort_ascending": [1005, 1042, 1098, 1111, 1218],
    "sort_descending": [1999, 1900, 1870, 1789, 1620],
    "sort_ascending_odd": [1005, 1111, 1307, 1361, 1503],
    "sort_ascending_even": [1042, 1098, 1218, 1234, 1456],
    "sort_descending_odd": [1999, 1789, 1503, 1361, 1307],
    "sort_descending_even": [1900, 1870, 1620, 1456, 1234],
    "sort_sum_ascending": [1111, 1005, 1042, 1503, 1620],
    "sort_sum_descending": [1999, 1789, 1098, 1870, 1456],
}

HAND_BOARDS = [
    (2, BOARD_2_DIGITS, BOARD_2_SOLUTIONS),
    (3, BOARD_3_DIGITS, BOARD_3_SOLUTIONS),
    (4, BOARD_4_DIGITS, BOARD_4_SOLUTIONS),
]
# Which hand boards is_unambiguous accepts: the digit-sum ties noted above are the only ones.
HAND_AMBIGUOUS = {
    (2, "sort_sum_ascending"),  # 3 / 21 tie in the first six
    (2, "sort_sum_descending"),  # 64 / 19 tie
    (3, "sort_sum_descending"),  # 419 / 347 tie on the fifth and sixth tokens
    (4, "sort_sum_ascending"),  # 1503 / 1620 tie
    (4, "sort_sum_descending"),  # 1870 / 1456 tie
}

PAPER_RULE_ORDER = [
    "sort_ascending",
    "sort_descending",
    "sort_ascending_odd",
    "sort_ascending_even",
    "sort_descending_odd",
    "sort_descending_even",
    "sort_sum_ascending",
    "sort_sum_descending",
]


def test_the_eight_rules_are_listed_in_the_papers_order_of_difficulty():
    assert list(SORTING_RULES) == PAPER_RULE_ORDER


@pytest.mark.parametrize("rule", PAPER_RULE_ORDER)
@pytest.mark.parametrize(("digits", "tokens", "solutions"), HAND_BOARDS, ids=["2d", "3d", "4d"])
def test_each_rule_solves_the_hand_checked_boards(rule, digits, tokens, solutions):
    board = Board(rule, digits, np.array(tokens))
    assert board.solution.tolist() == solutions[rule]
    assert get_rule(rule).solve(np.array(tokens).ravel()).tolist() == solutions[rule]


@pytest.mark.parametrize("rule", PAPER_RULE_ORDER)
@pytest.mark.parametrize(("digits", "tokens", "solutions"), HAND_BOARDS, ids=["2d", "3d", "4d"])
def test_is_unambiguous_rejects_exactly_the_hand_found_digit_sum_ties(
    rule, digits, tokens, solutions
):
    expected = (digits, rule) not in HAND_AMBIGUOUS
    assert is_unambiguous(np.array(tokens).ravel(), get_rule(rule)) is expected


def test_digit_sum_ties_are_broken_by_the_number_in_the_rules_direction():
    # 19 28 55 82 91 all have digit sum 10; 1 and 10 have digit sum 1.
    numbers = np.array([91, 19, 55, 28, 82, 10, 1])
    assert get_rule("sort_sum_ascending").order(numbers).tolist() == [1, 10, 19, 28, 55, 82, 91]
    assert get_rule("sort_sum_descending").order(numbers).tolist() == [91, 82, 55, 28, 19, 10, 1]


def test_digit_sum_adds_the_decimal_digits():
    assert [digit_sum(n) for n in (0, 7, 10, 99, 100, 947, 1999)] == [0, 7, 1, 18, 1, 20, 28]
    numbers = np.array([0, 7, 10, 99, 100, 947, 1999])
    np.testing.assert_array_equal(
        digit_sum(numbers), [reference_digit_sum(int(n)) for n in numbers]
    )


def test_is_unambiguous_is_false_with_fewer_than_five_qualifying_tokens():
    numbers = np.array([2, 4, 6, 8, 10, 11, 13, 15, 17])  # five even, four odd numbers
    assert not is_unambiguous(numbers, get_rule("sort_ascending_odd"))
    assert is_unambiguous(numbers, get_rule("sort_ascending_even"))


def test_is_unambiguous_accepts_a_tie_beyond_the_sixth_token():
    # sums 1 2 3 4 5 6 and then a tie 7 / 7 at the 7th and 8th tokens: the solution is forced
    numbers = np.array([1, 2, 3, 4, 5, 6, 7, 16])
    assert is_unambiguous(numbers, get_rule("sort_sum_ascending"))
    # a tie between the fifth and sixth tokens (5 and 14) decides which token is fifth
    assert not is_unambiguous(np.array([1, 2, 3, 4, 5, 14, 20]), get_rule("sort_sum_ascending"))


def test_solve_names_the_rule_when_too_few_tokens_qualify():
    with pytest.raises(ValueError, match=r"rule 'sort_descending_even' needs 5 .* the board has 2"):
        get_rule("sort_descending_even").solve(np.array([1, 3, 5, 7, 9, 2, 4]))


@settings(deadline=None, max_examples=300)
@given(
    rule=st.sampled_from(PAPER_RULE_ORDER),
    numbers=st.lists(st.integers(1, 1999), max_size=20, unique=True),
)
def test_rule_order_and_ambiguity_match_the_pairwise_reference(rule, numbers):
    array = np.array(numbers, dtype=np.int64)
    assert get_rule(rule).order(array).tolist() == reference_order(rule, numbers)
    assert is_unambiguous(array, get_rule(rule)) is reference_unambiguous(rule, numbers)


def test_get_rule_names_the_unknown_exercise():
    with pytest.raises(
        ValueError, match=r"unknown exercise \(sorting rule\) 'sort_random'.*sort_ascending"
    ):
        get_rule("sort_random")
    with pytest.raises(ValueError, match=r"unknown exercise .* None"):
        get_rule(None)


# --- boards -------------------------------------------------------------------------------


@settings(deadline=None, max_examples=25)
@given(seed=st.integers(0, 2**63 - 1))
@pytest.mark.parametrize("digits", [2, 3, 4])
@pytest.mark.parametrize("rule", PAPER_RULE_ORDER)
def test_generated_boards_are_solvable_unambiguous_and_drawn_from_the_pool(rule, digits, seed):
    board = generate_board(rule, digits, np.random.default_rng(seed))
    numbers = board.tokens.ravel().tolist()
    low, high = {2: (1, 99), 3: (100, 999), 4: (1000, 1999)}[digits]
    assert board.tokens.shape == (3, 5)
    assert board.rule == rule and board.digits == digits
    assert all(low <= n <= high for n in numbers)
    assert len(set(numbers)) == 15
    assert reference_unambiguous(rule, numbers)
    assert board.solution.tolist() == reference_order(rule, numbers)[:5]


@pytest.mark.parametrize("rule", PAPER_RULE_ORDER)
def test_generated_boards_reproduce_under_a_seed_and_differ_across_seeds(rule):
    first = generate_board(rule, 3, np.random.default_rng(2024))
    again = generate_board(rule, 3, np.random.default_rng(2024))
    np.testing.assert_array_equal(first.tokens, again.tokens)
    dealt = {
        tuple(generate_board(rule, 3, np.random.default_rng(s)).tokens.ravel()) for s in range(30)
    }
    assert len(dealt) == 30


def test_generated_tokens_reach_both_ends_of_every_pool():
    # 1500 boards x 15 tokens: missing one given number has odds below 1e-8 (fixed seed anyway)
    rng = np.random.default_rng(7)
    for digits, (low, high) in {2: (1, 99), 3: (100, 999), 4: (1000, 1999)}.items():
        boards = [generate_board("sort_ascending", digits, rng) for _ in range(1500)]
        seen = np.concatenate([board.tokens.ravel() for board in boards])
        assert (seen.min(), seen.max()) == (low, high)
        if digits == 2:
            assert set(seen.tolist()) == set(range(1, 100))


def test_consecutive_boards_from_one_generator_differ():
    rng = np.random.default_rng(0)
    boards = [tuple(generate_board("sort_ascending", 2, rng).tokens.ravel()) for _ in range(20)]
    assert len(set(boards)) == 20


def test_the_digit_pools_are_those_of_the_paper():
    assert DIGIT_POOLS == {2: (1, 99), 3: (100, 999), 4: (1000, 1999)}


def test_board_grid_shows_the_solution_row_filling_and_the_cells_emptying():
    board = Board("sort_ascending", 3, np.array(BOARD_3_DIGITS))
    np.testing.assert_array_equal(board.grid(), [[0, 0, 0, 0, 0], *BOARD_3_DIGITS])
    # after 123 (row 1, col 3) and 190 (row 2, col 4) are placed
    np.testing.assert_array_equal(
        board.grid(2),
        [
            [123, 190, 0, 0, 0],
            [512, 347, 908, 0, 661],
            [275, 834, 419, 756, 0],
            [603, 382, 947, 228, 571],
        ],
    )
    # all five: 228 (row 3, col 3), 275 (row 2, col 0) and 347 (row 1, col 1) leave too
    np.testing.assert_array_equal(
        board.grid(5),
        [
            [123, 190, 228, 275, 347],
            [512, 0, 908, 0, 661],
            [0, 834, 419, 756, 0],
            [603, 382, 947, 0, 571],
        ],
    )
    assert board.cell_of(123) == (1, 3) and board.cell_of(571) == (3, 4)


@pytest.mark.parametrize("tokens_placed", [-1, 6])
def test_board_grid_rejects_a_token_count_outside_0_to_5(tokens_placed):
    board = Board("sort_ascending", 3, np.array(BOARD_3_DIGITS))
    with pytest.raises(ValueError, match=rf"tokens_placed must be in 0\.\.5, got {tokens_placed}"):
        board.grid(tokens_placed)


def test_board_tokens_are_read_only():
    board = Board("sort_ascending", 3, np.array(BOARD_3_DIGITS))
    with pytest.raises(ValueError):
        board.tokens[0, 0] = 1


def test_cell_of_names_a_token_that_is_not_on_the_board():
    board = Board("sort_ascending", 3, np.array(BOARD_3_DIGITS))
    with pytest.raises(ValueError, match="token 100 is not on the board"):
        board.cell_of(100)


def test_board_rejects_bad_rules_digits_shapes_pools_and_duplicates():
    tokens = np.array(BOARD_3_DIGITS)
    with pytest.raises(ValueError, match=r"unknown exercise .*'sort_by_colour'"):
        Board("sort_by_colour", 3, tokens)
    with pytest.raises(ValueError, match=r"digits must be one of \[2, 3, 4\], got 5"):
        Board("sort_ascending", 5, tokens)
    with pytest.raises(ValueError, match=r"tokens must have shape \(3, 5\), got \(5, 3\)"):
        Board("sort_ascending", 3, tokens.T)
    with pytest.raises(ValueError, match=r"tokens must lie in 1000\.\.1999 for 4 digits"):
        Board("sort_ascending", 4, tokens)
    duplicated = tokens.copy()
    duplicated[2, 4] = duplicated[0, 0]
    with pytest.raises(ValueError, match="15 tokens of a board must be distinct"):
        Board("sort_ascending", 3, duplicated)


def test_generate_board_rejects_unknown_rules_and_digits():
    rng = np.random.default_rng(0)
    with pytest.raises(ValueError, match=r"unknown exercise .*'sort'"):
        generate_board("sort", 3, rng)
    with pytest.raises(ValueError, match=r"digits must be one of \[2, 3, 4\], got 1"):
        generate_board("sort_ascending", 1, rng)
    with pytest.raises(ValueError, match=r"digits must be one of .* got '3'"):
        validate_digits("3")


# --- enumerations -------------------------------------------------------------------------


def test_assistance_levels_follow_table_1():
    names = [level.name for level in AssistanceLevel]
    assert names == [
        "TURN_TAKING",
        "ENCOURAGEMENT",
        "RULES_REMINDER",
        "SUGGEST_ROW",
        "SUGGEST_AREA",
        "SUGGEST_TOKEN",
        "OFFER_TOKEN",
    ]
    assert [int(level) for level in AssistanceLevel] == list(range(7))
    assert AssistanceLevel.SUGGEST_ROW.state_name == "lev_3"
    assert "offer" in AssistanceLevel.OFFER_TOKEN.description.lower()
    assert DEFAULT_N_LEVELS == 7 and level_names() == tuple(f"lev_{k}" for k in range(7))


def test_patient_actions_follow_table_2_and_collapse_to_three_outcomes():
    assert PA_NAMES == PA_STATES
    assert PA_TO_OUTCOME.tolist() == [0, 0, 0, 1, 1, 1, 2]
    assert [pa.outcome for pa in PatientAction] == [Outcome.CORRECT] * 3 + [Outcome.WRONG] * 3 + [
        Outcome.TIMEOUT
    ]
    assert ES_NAMES == ("beginning", "middle", "end")
    assert attempt_names() == ("att_1", "att_2", "att_3", "att_4")
    assert DEFAULT_MAX_ATTEMPTS == 4 and DEFAULT_TIMEOUT == 15.0


def test_level_names_follow_a_configurable_l():
    assert level_names(2) == ("lev_0", "lev_1")
    assert level_names(9)[-1] == "lev_8"
    assert attempt_names(1) == ("att_1",)


@pytest.mark.parametrize("bad", [1, 0, -3])
def test_an_l_below_2_is_rejected_with_its_value(bad):
    with pytest.raises(ValueError, match=rf"n_levels \(L\) must be at least 2, got {bad}"):
        validate_n_levels(bad)
    with pytest.raises(ValueError, match=rf"n_levels \(L\) must be at least 2, got {bad}"):
        level_names(bad)


def test_non_integer_l_and_max_attempts_are_type_errors():
    for bad in (2.0, True, "7"):
        with pytest.raises(TypeError, match="n_levels must be an int"):
            validate_n_levels(bad)
        with pytest.raises(TypeError, match="max_attempts must be an int"):
            validate_max_attempts(bad)
    with pytest.raises(ValueError, match="max_attempts must be at least 1, got 0"):
        attempt_names(0)


# --- patient_action: reaction-time bins (Table 2) -------------------------------------------


@pytest.mark.parametrize(
    ("outcome", "seconds", "expected"),
    [
        # timeout 15 s: fast < 5 <= medium < 10 <= slow < 15 <= timeout
        (Outcome.CORRECT, 0.0, PatientAction.CORRECT_FAST),
        (Outcome.CORRECT, 4.99, PatientAction.CORRECT_FAST),
        (Outcome.CORRECT, 5.0, PatientAction.CORRECT_MEDIUM),
        (Outcome.CORRECT, 9.99, PatientAction.CORRECT_MEDIUM),
        (Outcome.CORRECT, 10.0, PatientAction.CORRECT_SLOW),
        (Outcome.CORRECT, 14.99, PatientAction.CORRECT_SLOW),
        (Outcome.CORRECT, 15.0, PatientAction.TIMEOUT),
        (Outcome.CORRECT, 40.0, PatientAction.TIMEOUT),
        (Outcome.WRONG, 1.0, PatientAction.WRONG_FAST),
        (Outcome.WRONG, 5.0, PatientAction.WRONG_MEDIUM),
        (Outcome.WRONG, 10.0, PatientAction.WRONG_SLOW),
        (Outcome.WRONG, 15.0, PatientAction.TIMEOUT),
        (Outcome.TIMEOUT, 2.0, PatientAction.TIMEOUT),
        (1, 6.0, PatientAction.WRONG_MEDIUM),  # plain ints work as outcomes
    ],
)
def test_patient_action_bins_reaction_times_at_thirds_of_the_timeout(outcome, seconds, expected):
    assert patient_action(outcome, seconds, 15.0) is expected


# Timeouts where 3 * t // timeout and the thresholds t < timeout / 3 disagree at the boundary.
@pytest.mark.parametrize("timeout", [15.0, 10.0, 5.0, 20.0, 0.3, 7.0, 0.19585917183436688, 1e-3])
def test_patient_action_boundaries_go_to_the_slower_bin_and_just_below_stays_faster(timeout):
    # The thresholds are the floats timeout / 3 and 2 * timeout / 3 (PatientAction's docstring).
    first, second = timeout / 3, 2 * timeout / 3
    below = lambda t: float(np.nextafter(t, 0.0))  # noqa: E731
    assert patient_action(Outcome.CORRECT, below(first), timeout) is PatientAction.CORRECT_FAST
    assert patient_action(Outcome.CORRECT, first, timeout) is PatientAction.CORRECT_MEDIUM
    assert patient_action(Outcome.WRONG, below(second), timeout) is PatientAction.WRONG_MEDIUM
    assert patient_action(Outcome.WRONG, second, timeout) is PatientAction.WRONG_SLOW
    assert patient_action(Outcome.WRONG, below(timeout), timeout) is PatientAction.WRONG_SLOW
    assert patient_action(Outcome.WRONG, timeout, timeout) is PatientAction.TIMEOUT


@settings(deadline=None, max_examples=300)
@given(
    timeout=st.floats(1e-3, 1e3),
    fraction=st.floats(0.0, 1.5),
    outcome=st.sampled_from([Outcome.CORRECT, Outcome.WRONG]),
)
def test_patient_action_matches_the_documented_comparisons(timeout, fraction, outcome):
    t = fraction * timeout
    if t >= timeout:
        expected = "timeout"
    else:
        speed = "fast" if t < timeout / 3 else "medium" if t < 2 * timeout / 3 else "slow"
        expected = f"{outcome.name.lower()}_{speed}"
    assert patient_action(outcome, t, timeout).state_name == expected


@pytest.mark.parametrize("seconds", [-0.1, float("nan"), float("inf")])
def test_patient_action_rejects_a_negative_or_non_finite_reaction_time(seconds):
    with pytest.raises(ValueError, match=r"reaction_time must be >= 0 seconds, got"):
        patient_action(Outcome.CORRECT, seconds, 15.0)


@pytest.mark.parametrize("timeout", [0.0, -1.0, float("nan")])
def test_patient_action_rejects_a_non_positive_timeout(timeout):
    with pytest.raises(ValueError, match=r"timeout must be > 0 seconds, got"):
        patient_action(Outcome.CORRECT, 1.0, timeout)


# --- exercise state and advance -------------------------------------------------------------


def test_exercise_state_is_beginning_middle_end_from_the_tokens_placed():
    assert [int(exercise_state(k)) for k in range(5)] == [0, 0, 1, 1, 2]
    np.testing.assert_array_equal(exercise_state(np.array([[4, 0], [2, 3]])), [[2, 0], [1, 1]])
    assert ExerciseState(int(exercise_state(3))).state_name == "middle"


@pytest.mark.parametrize("bad", [5, -1])
def test_exercise_state_rejects_a_finished_or_negative_token_count(bad):
    with pytest.raises(ValueError, match=r"tokens_placed must be in 0\.\.4"):
        exercise_state(bad)
    with pytest.raises(ValueError, match=r"tokens_placed must be in 0\.\.4"):
        exercise_state(np.array([0, bad]))


@pytest.mark.parametrize("max_attempts", [1, 2, 4, 5])
def test_advance_vectorised_matches_the_reference_rules_on_every_state(max_attempts):
    grid = np.array(
        list(itertools.product(range(5), range(1, max_attempts + 1), range(3))), dtype=np.int64
    )
    tokens, attempt, outcome = grid.T
    step = advance(tokens, attempt, outcome, max_attempts)
    expected = np.array([reference_advance(*row, max_attempts) for row in grid.tolist()])
    np.testing.assert_array_equal(step.tokens_placed, expected[:, 0])
    np.testing.assert_array_equal(step.attempt, expected[:, 1])
    np.testing.assert_array_equal(step.therapist_placed, expected[:, 2].astype(bool))
    np.testing.assert_array_equal(step.done, expected[:, 3].astype(bool))
    # the same shapes come back for a 2-d batch
    batch = advance(tokens.reshape(-1, 3), attempt.reshape(-1, 3), outcome.reshape(-1, 3))
    assert batch.done.shape == batch.attempt.shape == (len(grid) // 3, 3)


@pytest.mark.parametrize("max_attempts", [1, 4])
def test_advance_on_scalars_matches_the_reference_rules(max_attempts):
    for tokens, attempt, outcome in itertools.product(
        range(5), range(1, max_attempts + 1), range(3)
    ):
        step = advance(tokens, attempt, outcome, max_attempts)
        got = (
            int(step.tokens_placed),
            int(step.attempt),
            bool(step.therapist_placed),
            bool(step.done),
        )
        assert got == reference_advance(tokens, attempt, outcome, max_attempts)


def test_advance_hand_cases_with_the_default_four_attempts():
    assert advance(0, 1, Outcome.CORRECT)._asdict() == {
        "tokens_placed": 1,
        "attempt": 1,
        "therapist_placed": False,
        "done": False,
    }
    # a wrong move and a timeout both use up an attempt
    assert (
        int(advance(2, 1, Outcome.WRONG).attempt),
        int(advance(2, 3, Outcome.TIMEOUT).attempt),
    ) == (2, 4)
    # the fourth failure: the therapist places the token, the next one starts at attempt 1
    step = advance(2, 4, Outcome.TIMEOUT)
    assert (int(step.tokens_placed), int(step.attempt), bool(step.therapist_placed)) == (3, 1, True)
    # the fifth token ends the exercise, whoever places it
    assert bool(advance(4, 1, Outcome.CORRECT).done) and bool(advance(4, 4, Outcome.WRONG).done)


# --- Exercise --------------------------------------------------------------------------------


@pytest.fixture
def game() -> Exercise:
    # BOARD_3_DIGITS under sort_ascending: 123 190 228 275 347
    return Exercise(Board("sort_ascending", 3, np.array(BOARD_3_DIGITS)))


def test_a_correct_move_places_the_token_and_resets_the_attempt(game):
    move = game.move(123, reaction_time=3.0)
    assert move.action is PatientAction.CORRECT_FAST
    assert (move.token, move.attempt, move.number, move.therapist_placed) == (0, 1, 123, False)
    assert (game.tokens_placed, game.attempt, game.next_number) == (1, 1, 190)


def test_a_wrong_token_goes_back_and_uses_up_an_attempt(game):
    move = game.move(947, reaction_time=6.0)
    assert move.action is PatientAction.WRONG_MEDIUM
    assert (game.tokens_placed, game.attempt, game.next_number) == (0, 2, 123)
    # the token is back in its cell: it can be moved again, and the grid still shows it
    assert game.move(947, reaction_time=11.0).action is PatientAction.WRONG_SLOW
    assert game.board.grid(game.tokens_placed)[3, 2] == 947
    assert game.attempt == 3


def test_a_timeout_counts_as_a_failed_attempt(game):
    move = game.time_out()
    assert (move.action, move.number, move.attempt) == (PatientAction.TIMEOUT, None, 1)
    assert (game.tokens_placed, game.attempt) == (0, 2)
    # moving the right token at or after the timeout is a timeout too, and places nothing
    assert game.move(123, reaction_time=15.0).action is PatientAction.TIMEOUT
    assert (game.tokens_placed, game.attempt) == (0, 3)


def test_the_therapist_places_the_token_after_max_attempts_failures(game):
    game.move(947, 1.0)
    game.time_out()
    game.move(190, 1.0)  # the next solution token is still a wrong move now
    last = game.move(512, 1.0)
    assert (last.attempt, last.therapist_placed) == (4, True)
    assert (game.tokens_placed, game.attempt, game.next_number) == (1, 1, 190)
    assert [m.therapist_placed for m in game.moves] == [False, False, False, True]


def test_max_attempts_is_configurable():
    game = Exercise(Board("sort_ascending", 3, np.array(BOARD_3_DIGITS)), max_attempts=2)
    game.move(947, 1.0)
    assert game.move(947, 1.0).therapist_placed and game.tokens_placed == 1


def test_the_exercise_state_follows_the_tokens_and_the_game_ends_at_five(game):
    states = []
    for number in (123, 190, 228, 275, 347):
        assert not game.done
        states.append(game.move(number, 2.0).exercise_state)
    beginning, middle, end = ExerciseState
    assert states == [beginning, beginning, middle, middle, end]
    assert game.done and game.tokens_placed == 5
    assert [m.token for m in game.moves] == [0, 1, 2, 3, 4]


def test_moves_after_the_end_are_errors(game):
    for number in (123, 190, 228, 275, 347):
        game.move(number, 2.0)
    with pytest.raises(ValueError, match="the exercise is over"):
        game.move(512, 1.0)
    with pytest.raises(ValueError, match="the exercise is over"):
        game.time_out()
    with pytest.raises(ValueError, match="the exercise is over"):
        _ = game.next_number


def test_a_token_not_on_the_board_or_already_placed_is_an_error(game):
    with pytest.raises(ValueError, match="token 100 is not on the board"):
        game.move(100, 1.0)
    game.move(123, 1.0)
    with pytest.raises(ValueError, match="token 123 is already placed in the solution row"):
        game.move(123, 1.0)
    assert (game.tokens_placed, game.attempt, len(game.moves)) == (1, 1, 1)  # nothing recorded


def test_exercise_rejects_bad_timeouts_and_attempt_limits():
    board = Board("sort_ascending", 3, np.array(BOARD_3_DIGITS))
    with pytest.raises(ValueError, match="timeout must be > 0 seconds, got 0"):
        Exercise(board, timeout=0)
    with pytest.raises(ValueError, match="max_attempts must be at least 1, got 0"):
        Exercise(board, max_attempts=0)
    with pytest.raises(ValueError, match="reaction_time must be >= 0 seconds, got -1"):
        Exercise(board).move(123, -1)


def test_the_exercise_uses_its_own_timeout_for_the_bins():
    game = Exercise(Board("sort_ascending", 3, np.array(BOARD_3_DIGITS)), timeout=30.0)
    assert game.move(123, 12.0).action is PatientAction.CORRECT_MEDIUM  # 10 <= 12 < 20
    assert game.move(190, 25.0).action is PatientAction.CORRECT_SLOW
