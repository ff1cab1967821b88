"""Helpers of the session app's tests (tests/caresser_gym/app): a slow, obvious replay of the
exercise's rules and a small loop configuration."""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys
import time
import urllib.error
import urllib.request

import numpy as np
from budgets import APP, APP_FLAGS

SMALL, SMALL_FLAGS = APP, APP_FLAGS
"""Small GOAL and MCE-IRL budgets (tests/caresser_gym/budgets.py), and as ``caresser app``'s
options: the update still runs every step of Alg. 3."""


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


# --- the app's API in a test client ---------------------------------------------------------


def post(client, path, body):
    response = client.post(path, json=body)
    assert response.status_code == 200, response.get_json()
    return response.get_json()


def play(client, kind, rng, levels=None, exercise=None):
    """Play a whole session through the API: random levels (therapist) and moves; returns the
    moves made as (number or None, reaction time, level) and the board's 15 numbers.
    ``exercise``: the therapist's choice of exercise (exercise adaptation; None: none sent)."""
    start = {"kind": kind} | ({} if exercise is None else {"exercise": exercise})
    post(client, "/api/session/start", start)
    made, numbers = [], None
    while True:
        live = client.get("/api/state").get_json()["live"]
        if live is None or live["phase"] == "done":
            return made, numbers
        grid = np.array(live["board"]["grid"])
        if numbers is None:
            numbers = sorted(grid[1:].ravel().tolist())
        if live["phase"] == "choose_level":
            post(client, "/api/level", {"step": live["step"], "level": int(rng.integers(0, 7))})
            continue
        level = live["assistance"]["level"]
        if levels is not None:
            levels.append((live["state"], level))
        if rng.random() < 0.1:
            post(client, "/api/timeout", {"step": live["step"]})
            made.append((None, SMALL.timeout, level))
            continue
        on_board = [int(n) for n in grid[1:].ravel() if n]
        number = int(rng.choice(on_board))
        reaction = round(float(rng.uniform(0, SMALL.timeout)), 3)
        post(
            client,
            "/api/move",
            {
                "step": live["step"],
                "number": number,
                "reaction_time": reaction,
                "elapsed_time": 1.5,
            },
        )
        made.append((number, reaction, level))


# --- a server in a subprocess ---------------------------------------------------------------


class Server:
    """``caresser app`` in a subprocess; ``url`` is its therapist view."""

    def __init__(self, run_dir, *extra: str, port: int = 0, clinic: bool = False) -> None:
        env = dict(os.environ, PYTHONPATH=os.pathsep.join(sys.path), PYTHONUNBUFFERED="1")
        where = "--clinic" if clinic else "--run"  # run_dir: a clinic's folder then
        command = [sys.executable, "-m", "caresser_gym.cli", "app", where, str(run_dir)]
        command += ["--port", str(port), "--quiet", *SMALL_FLAGS, *extra]
        self.process = subprocess.Popen(
            command, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, env=env
        )
        self.lines: list[str] = []
        self.url = self.token = None
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline:
            line = self.process.stdout.readline()
            if not line:
                break
            self.lines.append(line.rstrip())
            found = re.search(r"therapist view: (http://\S+?/)(\?token=(\S+))?$", line.strip())
            if found:
                self.url, self.token = found.group(1), found.group(3)
            if line.startswith("press Ctrl-C"):
                return
        self.process.kill()
        raise RuntimeError(
            "the app did not start:\n" + "\n".join(self.lines) + self.process.stdout.read()
        )

    @property
    def port(self) -> int:
        return int(self.url.rsplit(":", 1)[1].strip("/"))

    def request(self, path: str, body=None, *, token: str | None = None, headers=None):
        """(status, JSON or text) of a request; a body makes it a JSON POST."""
        data = None if body is None else json.dumps(body).encode()
        request = urllib.request.Request(
            self.url.rstrip("/") + path, data=data, headers=headers or {}
        )
        if body is not None:
            request.add_header("Content-Type", "application/json")
        if token is not None:
            request.add_header("X-Caresser-Token", token)
        try:
            with urllib.request.urlopen(request, timeout=60) as response:
                status, raw = response.status, response.read()
        except urllib.error.HTTPError as err:
            status, raw = err.code, err.read()
        try:
            return status, json.loads(raw)
        except ValueError:
            return status, raw.decode(errors="replace")

    def state(self, **kw):
        status, state = self.request("/api/state", **kw)
        assert status == 200, state
        return state

    def wait_job(self, timeout: float = 300):
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            state = self.state(token=self.token)
            if state["job"] and state["job"]["status"] != "running":
                return state
            time.sleep(0.2)
        raise AssertionError("the update did not finish")

    def kill(self) -> None:
        """SIGKILL: no clean-up of any kind (the end of the browser tests' servers too: a clean
        stop is test_server's to check, and costs a second or more of the server's exit);
        what it printed goes to ``lines``."""
        self.process.kill()
        self.process.wait()
        self.lines += self.process.stdout.read().splitlines()
        self.process.stdout.close()

    def stop(self) -> None:
        """SIGTERM, as a service manager stops it; what it printed since start goes to
        ``lines``."""
        if self.process.poll() is None:
            self.process.terminate()
            try:
                self.process.wait(20)
            except subprocess.TimeoutExpired:
                self.kill()
        self.lines += self.process.stdout.read().splitlines()
        self.process.stdout.close()
