"""Tests of caresser_gym.envs.render through Caresser-v0's render modes."""

from __future__ import annotations

import numpy as np
import pytest

from caresser_gym.envs.caresser import CaresserEnv


def test_ansi_render_shows_the_board_and_the_last_move():
    env = CaresserEnv(render_mode="ansi")
    env.reset(seed=0)
    text = env.render()
    assert isinstance(text, str)
    assert "exercise starts" in text
    assert "sort_descending_odd (3 digits) - beginning, attempt 1" in text
    for number in env.board.tokens.ravel():
        assert str(number) in text
    lines = text.splitlines()
    assert lines[1].replace("|", "").split() == ["."] * 5  # the empty solution row
    for _ in range(100):
        *_, info = env.step(5)
        if info["tokens_placed"] >= 1:
            break
    text = env.render()
    assert f"assistance suggest_token -> {info['patient_action']}" in text
    placed = text.splitlines()[1].replace("|", "").split()
    assert placed[0] == str(env.board.solution[0])


def test_rgb_render_is_an_rgb_image():
    env = CaresserEnv(render_mode="rgb_array")
    env.reset(seed=0)
    image = env.render()
    assert isinstance(image, np.ndarray) and image.dtype == np.uint8
    assert image.ndim == 3 and image.shape[2] == 3 and min(image.shape[:2]) > 100
    assert image.std() > 0  # not a blank canvas
    env.step(0)
    assert env.render().shape == image.shape


def test_render_without_a_mode_warns_and_returns_none():
    env = CaresserEnv()
    env.reset(seed=0)
    with pytest.warns(UserWarning, match="render\\(\\) was called without a render_mode"):
        assert env.render() is None


def test_metadata_lists_the_render_modes():
    assert CaresserEnv.metadata["render_modes"] == ["ansi", "rgb_array"]
    assert CaresserEnv.metadata["render_fps"] > 0
