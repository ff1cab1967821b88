"""The examples in irl's docstrings run and print what they claim (tested docs)."""

from __future__ import annotations

import doctest
import inspect

import pytest

import irl
from irl import demonstrations, features, mce, mdp, occupancy, planning

pytestmark = pytest.mark.usefixtures("float64")

MODULES = [irl, mdp, planning, occupancy, features, demonstrations, mce]


def _docstrings():
    """(name, docstring) for every module and public object with an example."""
    found = []
    for module in MODULES:
        if ">>>" in (module.__doc__ or ""):
            found.append((module.__name__, module.__doc__))
    for name in irl.__all__:
        obj = getattr(irl, name)
        doc = inspect.getdoc(obj) or ""
        if ">>>" in doc:
            found.append((f"irl.{name}", doc))
    return found


@pytest.mark.parametrize(("name", "doc"), _docstrings(), ids=[n for n, _ in _docstrings()])
def test_docstring_examples_run(name, doc):
    parser = doctest.DocTestParser()
    test = parser.get_doctest(doc, {}, name, None, 0)
    runner = doctest.DocTestRunner(optionflags=doctest.ELLIPSIS | doctest.NORMALIZE_WHITESPACE)
    runner.run(test)
    assert runner.failures == 0, f"{name}: {runner.failures} failing example(s)"


def test_every_public_name_is_documented():
    for name in irl.__all__:
        assert inspect.getdoc(getattr(irl, name)), f"irl.{name} has no docstring"
