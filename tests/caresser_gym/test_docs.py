"""The examples in caresser_gym's docstrings run and print what they claim (tested docs)."""

from __future__ import annotations

import doctest
import importlib
import pkgutil

import pytest

import caresser_gym


def _modules() -> list[str]:
    names = ["caresser_gym"]
    names += [m.name for m in pkgutil.walk_packages(caresser_gym.__path__, "caresser_gym.")]
    return sorted(names)


@pytest.mark.parametrize("name", _modules())
def test_docstring_examples_run(name):
    module = importlib.import_module(name)
    finder = doctest.DocTestFinder(exclude_empty=True)
    runner = doctest.DocTestRunner(optionflags=doctest.ELLIPSIS | doctest.NORMALIZE_WHITESPACE)
    for test in finder.find(module, name, module=module):
        runner.run(test)
    assert runner.failures == 0, f"{name}: {runner.failures} failing example(s)"


def test_the_docstring_examples_are_found():
    # A guard against a finder that silently finds nothing: these modules have examples.
    finder = doctest.DocTestFinder(exclude_empty=True)
    for name in ("caresser_gym._checks", "caresser_gym._sampling", "caresser_gym.task.exercise"):
        module = importlib.import_module(name)
        assert sum(len(t.examples) for t in finder.find(module, name, module=module)) > 0, name
