"""Every Python block of the README, irl/README.md and the documentation site runs alone.

Each fenced ``python`` block runs by itself, in a fresh interpreter, from an empty directory
that is not the checkout (so a relative path to the repository's files fails, as it does for
a user who installed the package), with the Minari datasets path in that directory: a block
that needs a name from another block fails with NameError, as it would for a reader who
copied it alone. It must also print no warning (a ``PrecisionWarning`` from ``irl``, a JAX
dtype warning, a deprecation), since a reader would see it.

Where a block's own budget would take long, the test shrinks it with an exact substitution,
listed in ``SMALL_BUDGETS``; each must match exactly once, so that a changed block cannot
silently run at its full budget or stop being shrunk. The blocks that still take more than a
few seconds (a JAX compilation, training) are marked slow by ``SLOW``.
"""

from __future__ import annotations

import re
import subprocess
import sys

import pytest
from processes import ROOT, checkout_env

BLOCK = re.compile(r"^```python\n(.*?)^```$", re.DOTALL | re.MULTILINE)
FILES = [
    "README.md",
    "irl/README.md",
    *sorted(p.relative_to(ROOT).as_posix() for p in (ROOT / "docs").rglob("*.md")),
]
SMALL_BUDGETS: dict[str, list[tuple[str, str]]] = {
    "README.md": [("seed=0).learn(2_048)", "seed=0, n_steps=64, batch_size=64).learn(64)")],
    # PPO's smallest update: one rollout of 16 steps in each of the 4 environments, one minibatch
    "docs/guide/ecosystem.md": [
        ("seed=0).learn(5_000)", "seed=0, n_steps=16, batch_size=64).learn(64)")
    ],
}
SLOW: set[tuple[str, int]] = {
    ("README.md", 0),  # torch and Stable-Baselines3's imports, a PPO update
    ("README.md", 1),  # MCE-IRL on FrozenLake: compiling the solver
    ("irl/README.md", 0),  # MCE-IRL on a corridor: compiling the solver
    ("docs/guide/tour.md", 1),  # GOAL's episodes and MCE-IRL on the bundled patient
    ("docs/guide/tour.md", 2),  # mce_irl and mce_irl_batch: two compilations
    ("docs/guide/ecosystem.md", 1),  # Stable-Baselines3's PPO
    ("docs/guide/ecosystem.md", 2),  # GOAL's episodes to a Minari dataset and back
    ("docs/results/irl-vs-rl.md", 0),  # one benchmark cell
    ("docs/results/learners.md", 0),  # a learner evaluated in two benchmark cells
}
"""(file, block index) of the blocks that take more than about five seconds (measured one by
one on a shared two-core machine: 4-50 s; the others take about 1 s)."""
EXPECTED_LAST_LINE = {("irl/README.md", 0): "True [1 1 0]"}  # the corridor: right, right, goal
TIMEOUT = 300


def python_blocks(name: str) -> list[str]:
    return BLOCK.findall((ROOT / name).read_text())


def with_small_budgets(name: str, code: str) -> str:
    """``code`` (one block of ``name``) with the file's substitutions that apply to it."""
    for old, new in SMALL_BUDGETS.get(name, []):
        code = code.replace(old, new)
    return code


BLOCKS = [(name, index) for name in FILES for index in range(len(python_blocks(name)))]


def test_the_blocks_are_found_and_every_shrunk_block_exists():
    names = {name for name, _ in BLOCKS}
    assert {"README.md", "irl/README.md", "docs/guide/tour.md"} <= names
    assert len(python_blocks("README.md")) == 2  # the Gymnasium + SB3 and the irl quickstarts
    for name, substitutions in SMALL_BUDGETS.items():
        code = "\n".join(python_blocks(name))
        for old, _ in substitutions:  # a changed block would otherwise run at its full budget
            assert code.count(old) == 1, f"{name}: the block to shrink changed: {old!r}"
    assert SLOW <= set(BLOCKS) and set(EXPECTED_LAST_LINE) <= set(BLOCKS)


@pytest.mark.parametrize(
    ("name", "index"),
    [pytest.param(*b, marks=pytest.mark.slow) if b in SLOW else b for b in BLOCKS],
    ids=[f"{name}#{index}" for name, index in BLOCKS],
)
def test_every_python_block_runs_alone_without_a_warning(name, index, tmp_path):
    code = with_small_budgets(name, python_blocks(name)[index])
    script = tmp_path / "block.py"
    script.write_text(code)
    # The block's temporary files go to the test's folder: Stable-Baselines3's default logger
    # makes an empty SB3-<time> folder in the temporary directory on every training.
    (tmp_path / "tmp").mkdir()
    env = checkout_env(
        MINARI_DATASETS_PATH=str(tmp_path / "minari"),
        MPLBACKEND="Agg",
        TMPDIR=str(tmp_path / "tmp"),
    )
    done = subprocess.run(
        [sys.executable, str(script)],
        env=env,
        cwd=tmp_path,
        capture_output=True,
        text=True,
        timeout=TIMEOUT,
    )
    assert done.returncode == 0, f"{name} block {index}:\n{done.stderr[-4000:]}"
    warnings = [line for line in done.stderr.splitlines() if "Warning" in line]
    assert not warnings, f"{name} block {index} warns:\n" + "\n".join(warnings)
    if (name, index) in EXPECTED_LAST_LINE:
        assert done.stdout.splitlines()[-1] == EXPECTED_LAST_LINE[name, index]
