"""Table 1 on the tablet (caresser_gym.app.assistance): utterances and highlights."""

from __future__ import annotations

import numpy as np
import pytest

from caresser_gym.app.assistance import LEVEL_NAMES, assist, feedback, level_label, rule_text
from caresser_gym.task.exercise import AssistanceLevel, Exercise, generate_board


@pytest.fixture
def board():
    return generate_board("sort_descending_odd", 3, np.random.default_rng(11))


def correct_cell(board, placed):
    rows, cols = np.nonzero(board.tokens == board.solution[placed])
    return int(rows[0]) + 1, int(cols[0])


def test_the_levels_are_table_1_s_in_order():
    assert [LEVEL_NAMES[level] for level in AssistanceLevel] == [
        "Turn taking",
        "Encouragement",
        "Rules reminder",
        "Pointing a line",
        "Pointing an area",
        "Pointing a token",
        "Offering a token",
    ]
    assert level_label(3) == "lev_3 · Pointing a line"


def test_each_level_says_table_1_s_words_and_points_at_the_correct_token(board):
    rng = np.random.default_rng(0)
    for placed in range(5):
        cell = correct_cell(board, placed)
        said = [assist(level, board, placed, 1, rng) for level in range(7)]
        assert said[0].utterance == "It is your turn, please move a token"
        assert said[1].utterance == "Come on, I know you can do it"
        assert said[2].utterance == "Remember, you need to sort the odd numbers in descending order"
        assert said[3].utterance == "The correct token is on this line" and said[3].row == cell[0]
        assert cell in said[4].area
        assert said[5].token == cell and said[5].utterance.endswith(str(board.solution[placed]))
        assert said[6].offered == cell and said[6].utterance.startswith(
            "The token to move is this one"
        )
        for a in said[:3]:
            assert (a.row, a.area, a.token, a.offered) == (None, (), None, None)


def test_the_area_is_a_2_by_2_block_of_the_token_rows_and_reads_out_its_tokens(board):
    for seed in range(40):
        rng = np.random.default_rng(seed)
        placed = seed % 5
        a = assist(4, board, placed, 1, rng)
        rows = sorted({r for r, _ in a.area})
        cols = sorted({c for _, c in a.area})
        assert len(a.area) == 4 and rows[1] == rows[0] + 1 and cols[1] == cols[0] + 1
        assert 1 <= rows[0] and rows[1] <= 3 and 0 <= cols[0] and cols[1] <= 4
        grid = board.grid(placed)
        listed = [int(grid[r, c]) for r, c in a.area if grid[r, c]]
        assert a.utterance.endswith(", ".join(map(str, listed)))
        assert int(board.solution[placed]) in listed


def test_encouragement_changes_with_the_attempt(board):
    rng = np.random.default_rng(0)
    said = [assist(1, board, 0, attempt, rng).utterance for attempt in (1, 2, 3, 4)]
    assert said == [
        "Come on, I know you can do it",
        "Try to pay more attention to the numbers, I believe in you",
        "Don't be afraid to make mistakes, move a token!",
        "Don't be afraid to make mistakes, move a token!",
    ]


def test_feedback_follows_table_1_s_appraisal_and_tangible_support(board):
    game = Exercise(board, max_attempts=2)
    wrong = next(int(n) for n in board.tokens.ravel() if n != game.next_number)
    assert feedback(game.move(game.next_number, 1.0), game.done) == "That was a great move!"
    assert "not an easy task" in feedback(game.move(wrong, 1.0), game.done)
    assert "I will move the correct token" in feedback(game.move(wrong, 1.0), game.done)
    assert feedback(game.time_out(), game.done) == "Take your time. Let me help you"


def test_bad_levels_and_rules_get_clear_errors(board):
    rng = np.random.default_rng(0)
    with pytest.raises(ValueError, match=r"assistance level must be an int in 0..6, got 7"):
        assist(7, board, 0, 1, rng)
    with pytest.raises(ValueError, match=r"tokens_placed must be in 0..4, got 5"):
        assist(0, board, 5, 1, rng)
    with pytest.raises(ValueError, match="unknown exercise"):
        rule_text("sort_by_colour")
