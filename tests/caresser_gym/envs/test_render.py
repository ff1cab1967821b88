"""Tests of caresser_gym.envs.render through Caresser-v0's render modes."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import caresser_gym  # noqa: F401  (registers Caresser-v0)
from caresser_gym.envs.caresser import CaresserEnv
from caresser_gym.envs.render import board_image


def test_ansi_render_shows_the_board_and_the_last_move():
    env = CaresserEnv(render_mode="ansi")
    env.reset(seed=0)
    text = env.render()
    assert isinstance(text, str)
    assert "exercise starts; return 0.00" in text
    assert "sort_descending_odd (3 digits) - beginning, attempt 1" in text
    for number in env.board.tokens.ravel():
        assert str(number) in text
    lines = text.splitlines()
    assert lines[1].replace("|", "").split() == ["."] * 5  # the empty solution row
    total = 0.0
    for _ in range(100):
        _, reward, *_, info = env.step(5)
        total += reward
        if info["tokens_placed"] >= 1:
            break
    text = env.render()
    move = f"assistance suggest_token -> {info['patient_action']}"
    assert f"{move}: reward {reward:+.2f}; return {total:.2f}" in text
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


def test_the_rgb_frame_shows_the_reward_of_the_move_and_the_return():
    # The frame is the board drawn with the exercise as title and, as caption, the move with
    # its reward and the return so far (as the ansi frame writes them).
    env = CaresserEnv(render_mode="rgb_array")
    env.reset(seed=3)
    rewards = []
    for level in (0, 3, 6):
        _, reward, *_, info = env.step(level)
        rewards.append(reward)
    frame = env.render()
    title = f"sort_descending_odd (3 digits) - {info['exercise_state']}, attempt {info['attempt']}"
    caption = (
        f"assistance offer_token -> {info['patient_action']}: reward {rewards[-1]:+.2f}; "
        f"return {sum(rewards):.2f}"
    )
    np.testing.assert_array_equal(frame, board_image(info["board"], title, caption))
    other = board_image(info["board"], title, caption.replace("return", "total"))
    assert not np.array_equal(frame, other)  # the caption is drawn: a changed one shows


def test_render_without_a_mode_warns_and_returns_none():
    env = CaresserEnv()
    env.reset(seed=0)
    with pytest.warns(UserWarning, match="render\\(\\) was called without a render_mode"):
        assert env.render() is None


def test_metadata_lists_the_render_modes():
    assert CaresserEnv.metadata["render_modes"] == ["ansi", "human", "rgb_array"]
    assert CaresserEnv.metadata["render_fps"] > 0


def test_human_mode_prints_every_frame_and_is_not_wrapped_by_gymnasium(capsys):
    # "human" is the env's own mode: gym.make adds no HumanRendering wrapper (which would
    # need pygame); reset and every step print the ansi frame, and render() returns None.
    env = gym.make("Caresser-v0", render_mode="human")
    wrapper = env
    while isinstance(wrapper, gym.Wrapper):
        assert not isinstance(wrapper, gym.wrappers.HumanRendering)
        wrapper = wrapper.env
    env.reset(seed=0)
    start = capsys.readouterr().out
    assert "exercise starts; return 0.00" in start
    _, reward, *_ = env.step(2)
    frame = capsys.readouterr().out
    assert "assistance rules_reminder -> " in frame and f"reward {reward:+.2f}" in frame
    text = CaresserEnv(render_mode="ansi")
    text.reset(seed=0)
    text.step(2)
    assert frame == text.render() + "\n"
    assert env.render() is None and capsys.readouterr().out == frame
