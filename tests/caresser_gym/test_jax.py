"""Tests of caresser_gym._jax: where JAX's persistent compilation cache goes, that JAX uses it
whether it is imported before or after caresser_gym, that the user's own JAX settings win, and
that a second ``caresser learn`` process compiles nothing."""

from __future__ import annotations

import json
import os
import sys
from pathlib import Path

import pytest
from processes import checkout_env, run_python

from caresser_gym import _jax

OUR_VARIABLES = ("CARESSER_JAX_CACHE", "CARESSER_JAX_CACHE_DIR")
JAX_VARIABLES = (
    "JAX_COMPILATION_CACHE_DIR",
    "JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS",
    "JAX_PERSISTENT_CACHE_MIN_ENTRY_SIZE_BYTES",
)

# Prints JAX's cache settings as JSON after running the code before it.
REPORT = """
import json, os, jax
print(json.dumps({
    "dir": jax.config.jax_compilation_cache_dir,
    "min_time": jax.config.jax_persistent_cache_min_compile_time_secs,
    "min_size": jax.config.jax_persistent_cache_min_entry_size_bytes,
    "off": os.environ.get("CARESSER_JAX_CACHE"),
}))
"""


def clean_env(**variables: str) -> dict[str, str]:
    """This process's environment without any cache variable, plus ``variables``."""
    env = {k: v for k, v in os.environ.items() if k not in OUR_VARIABLES + JAX_VARIABLES}
    return checkout_env(env, **variables)


def python(code: str, env: dict[str, str], cwd: Path | None = None) -> str:
    return run_python(["-c", code], env, cwd=cwd)


def jax_settings(before: str, env: dict[str, str]) -> dict:
    return json.loads(python(before + REPORT, env).splitlines()[-1])


@pytest.fixture
def no_cache_variables(monkeypatch):
    for name in OUR_VARIABLES:
        monkeypatch.delenv(name, raising=False)


@pytest.mark.skipif(sys.platform in ("win32", "darwin"), reason="the XDG layout is Linux's")
def test_the_cache_is_in_the_users_xdg_cache_directory_by_default(
    no_cache_variables, monkeypatch, tmp_path
):
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))
    assert _jax.cache_dir() == tmp_path / "caresser-gym" / "jax"
    monkeypatch.setenv("XDG_CACHE_HOME", "relative/cache")  # invalid by the XDG spec: ignored
    assert _jax.cache_dir() == Path.home() / ".cache" / "caresser-gym" / "jax"
    monkeypatch.delenv("XDG_CACHE_HOME")
    assert _jax.cache_dir() == Path.home() / ".cache" / "caresser-gym" / "jax"


def test_a_variable_moves_the_cache_and_another_turns_it_off(
    no_cache_variables, monkeypatch, tmp_path
):
    monkeypatch.setenv("CARESSER_JAX_CACHE_DIR", str(tmp_path / "elsewhere"))
    assert _jax.cache_dir() == tmp_path / "elsewhere"
    monkeypatch.setenv("CARESSER_JAX_CACHE_DIR", "~/jax-cache")
    assert _jax.cache_dir() == Path.home() / "jax-cache"
    for off in ("0", "off", "False", " no "):
        monkeypatch.setenv("CARESSER_JAX_CACHE", off)
        assert _jax.cache_dir() is None
    monkeypatch.setenv("CARESSER_JAX_CACHE", "1")
    assert _jax.cache_dir() == Path.home() / "jax-cache"


@pytest.mark.parametrize(
    "before",
    ["import sys, caresser_gym; assert 'jax' not in sys.modules\n", "import jax, caresser_gym\n"],
    ids=["caresser_gym-first", "jax-first"],
)
def test_importing_caresser_gym_points_jax_at_the_cache_with_thresholds_that_keep_everything(
    before, tmp_path
):
    # Before JAX is imported, caresser_gym sets the variables JAX reads at start-up (and
    # does not import JAX); after, it updates jax.config. Either way JAX caches every program.
    settings = jax_settings(before, clean_env(CARESSER_JAX_CACHE_DIR=str(tmp_path)))
    assert settings == {"dir": str(tmp_path), "min_time": 0.0, "min_size": -1, "off": None}


@pytest.mark.parametrize(
    "before",
    [
        "import caresser_gym\n",
        "import jax\njax.config.update('jax_compilation_cache_dir', 'mine')\nimport caresser_gym\n",
    ],
    ids=["variable", "jax-config"],
)
def test_a_cache_the_user_gave_jax_is_left_as_it_is(before, tmp_path):
    env = clean_env(CARESSER_JAX_CACHE_DIR=str(tmp_path))
    if "update" not in before:
        env["JAX_COMPILATION_CACHE_DIR"] = "mine"
    settings = jax_settings(before, env)
    assert settings == {"dir": "mine", "min_time": 1.0, "min_size": 0, "off": None}


def test_a_threshold_the_user_set_wins(tmp_path):
    env = clean_env(
        CARESSER_JAX_CACHE_DIR=str(tmp_path), JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS="0.5"
    )
    settings = jax_settings("import caresser_gym\n", env)
    assert settings == {"dir": str(tmp_path), "min_time": 0.5, "min_size": -1, "off": None}


@pytest.mark.parametrize(
    ("before", "env"),
    [
        ("import caresser_gym\n", {"CARESSER_JAX_CACHE": "off"}),
        (
            "from caresser_gym.cli import main\n"
            "main(['--no-jax-cache', 'simulate', '--episodes', '1', '--out', 'e.csv'])\n",
            {},
        ),
        (
            "import jax, caresser_gym._jax as c\nc.disable_compilation_cache()\n",
            {},
        ),
    ],
    ids=["variable", "cli-flag", "jax-imported-then-disabled"],
)
def test_the_cache_is_off_with_the_variable_or_the_flag(before, env, tmp_path):
    # Off also for the processes this one starts (a sweep's workers): CARESSER_JAX_CACHE=0.
    env = clean_env(CARESSER_JAX_CACHE_DIR=str(tmp_path / "cache"), **env)
    settings = json.loads(python(before + REPORT, env, cwd=tmp_path).splitlines()[-1])
    assert settings["dir"] is None and settings["off"] in ("0", "off")
    assert not (tmp_path / "cache").exists()


# Runs `caresser learn` in this process and prints how many programs XLA compiled: JAX's
# compile event also times a program read from the persistent cache, so hits are subtracted.
LEARN = """
import sys
import caresser_gym.cli as cli
import jax.monitoring
events = []
jax.monitoring.register_event_duration_secs_listener(lambda event, s, **kw: events.append(event))
jax.monitoring.register_event_listener(lambda event, **kw: events.append(event))
assert cli.main(sys.argv[1:] + ["learn", "--episodes", "e.csv", "--out", "out"]) == 0
compiled = events.count("/jax/core/compile/backend_compile_duration")
print(compiled - events.count("/jax/compilation_cache/cache_hits"))
"""


@pytest.mark.slow
def test_a_second_learn_process_compiles_nothing_and_no_jax_cache_compiles_again(tmp_path):
    from caresser_gym.cli import main

    cache = tmp_path / "cache"
    env = clean_env(CARESSER_JAX_CACHE_DIR=str(cache))
    # The episodes come from this process: only the learning processes' compilations count.
    assert main(["simulate", "--episodes", "20", "--out", str(tmp_path / "e.csv")]) == 0

    def learn(*flags: str) -> int:
        return int(run_python(["-c", LEARN, *flags], env, cwd=tmp_path).splitlines()[-1])

    first = learn()
    entries = sorted(p.name for p in cache.iterdir())
    assert first >= 5 and len(entries) >= first  # every program was kept, however small
    assert learn() == 0
    assert learn("--no-jax-cache") == first
    assert sorted(p.name for p in cache.iterdir()) == entries
