"""Every Python snippet of README.md and irl/README.md runs, as a reader would run them.

The fenced ``python`` blocks of each file run in order, in one fresh interpreter, from an empty
directory that is not the checkout (so a relative path to the repository's files fails, as it
does for a user who installed the package), with the Minari datasets path in that directory.
Where a snippet's own budget would take minutes, the test shrinks it with an exact
substitution, listed here; each must match exactly once, so that a changed snippet cannot
silently run at its full budget or stop being shrunk.
"""

from __future__ import annotations

import re

import pytest
from processes import ROOT, checkout_env, run_python

FILES = ["README.md", "irl/README.md"]
SMALL_BUDGETS: dict[str, list[tuple[str, str]]] = {}
BLOCK = re.compile(r"^```python\n(.*?)^```$", re.DOTALL | re.MULTILINE)


def python_blocks(name: str) -> list[str]:
    return BLOCK.findall((ROOT / name).read_text())


def with_small_budgets(name: str, code: str) -> str:
    for old, new in SMALL_BUDGETS.get(name, []):
        assert code.count(old) == 1, f"{name}: the snippet to shrink changed: {old!r}"
        code = code.replace(old, new)
    return code


def test_the_snippets_are_found():
    assert len(python_blocks("README.md")) >= 6
    assert len(python_blocks("irl/README.md")) >= 1


@pytest.mark.slow
@pytest.mark.parametrize("name", FILES)
def test_every_snippet_runs_in_order_from_another_directory(name, tmp_path):
    code = with_small_budgets(name, "\n\n".join(python_blocks(name)))
    script = tmp_path / "snippets.py"
    script.write_text(code)
    env = checkout_env(MINARI_DATASETS_PATH=str(tmp_path / "minari"), MPLBACKEND="Agg")
    out = run_python([str(script)], env, cwd=tmp_path, timeout=900)
    if name == "irl/README.md":  # the corridor's greedy policy: right, right, (goal)
        assert out.splitlines()[-1] == "True [1 1 0]"
