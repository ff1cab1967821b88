"""Helpers of the session app's tests (tests/caresser_gym/app): a slow, obvious replay of the
exercise's rules and a small loop configuration."""

from __future__ import annotations

from caresser_gym.goal import GoalConfig
from caresser_gym.pipeline import CaresserConfig
from caresser_gym.policy import LearningConfig

SMALL = CaresserConfig(
    goal=GoalConfig(epochs=1, runs=20),
    learning=LearningConfig(max_iterations=30),
    timeout=6.0,
)
"""Small GOAL and MCE-IRL budgets: the update still runs every step of Alg. 3."""
SMALL_FLAGS = ["--epochs", "1", "--runs", "20", "--irl-iterations", "30", "--timeout", "6"]
"""The same settings as ``caresser app`` options."""


def digit_sum(n: int) -> int:
    return sum(int(d) for d in str(n))


def slow_solution(numbers: list[int], rule: str) -> list[int]:
    """The five tokens to place, written out rule by rule (Sect. 3)."""
    odd = [n for n in numbers if n % 2 == 1]
    even = [n for n in numbers if n % 2 == 0]
    by_rule = {
        "sort_ascending": sorted(numbers),
        "sort_descending": sorted(numbers, reverse=True),
        "sort_ascending_odd": sorted(odd),
        "sort_ascending_even": sorted(even),
        "sort_descending_odd": sorted(odd, reverse=True),
        "sort_descending_even": sorted(even, reverse=True),
        "sort_sum_ascending": sorted(numbers, key=lambda n: (digit_sum(n), n)),
        "sort_sum_descending": sorted(numbers, key=lambda n: (digit_sum(n), n), reverse=True),
    }
    return by_rule[rule][:5]


def slow_replay(numbers, rule, moves, *, max_attempts, timeout):
    """What the rules of Sect. 3 make of a list of moves, written as plainly as possible.

    Args:
      numbers: the 15 tokens on the board.
      rule: the exercise.
      moves: ``(number or None for no move, reaction time, assistance level)`` tuples.

    Returns:
      The expected log rows: (token, exercise_state, attempt, assistance, outcome).
    """
    solution = slow_solution(list(numbers), rule)
    placed, attempt, rows = 0, 1, []
    for number, reaction, level in moves:
        if placed == 5:
            raise AssertionError("more moves than the exercise has")
        if number is None or reaction >= timeout:
            outcome = "timeout"
        else:
            kind = "correct" if number == solution[placed] else "wrong"
            if reaction < timeout / 3:
                speed = "fast"
            elif reaction < 2 * timeout / 3:
                speed = "medium"
            else:
                speed = "slow"
            outcome = f"{kind}_{speed}"
        stage = "beginning" if placed < 2 else "middle" if placed < 4 else "end"
        rows.append((placed, stage, attempt, f"lev_{level}", outcome))
        if outcome.startswith("correct"):
            placed, attempt = placed + 1, 1
        elif attempt == max_attempts:  # the therapist places the token
            placed, attempt = placed + 1, 1
        else:
            attempt += 1
    return rows
