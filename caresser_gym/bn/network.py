"""pgmpy networks from the CPD models, and BIF files.

pgmpy is imported lazily (it takes seconds to import), so that ``import caresser_gym`` and
``gym.make("Caresser-v0")`` stay fast when no network object or BIF file is involved.
"""

from __future__ import annotations

import functools
import os
import threading
import warnings
from pathlib import Path
from typing import TypeVar

import numpy as np

from caresser_gym.bn.models import ATT, ES, PA, TAB, PatientModel, TherapistModel, _Network
from caresser_gym.records.io import write_atomic
from caresser_gym.task.exercise import ES_NAMES, PA_NAMES

M = TypeVar("M", bound=_Network)


def to_network(model: _Network):
    """Build and check the pgmpy ``DiscreteBayesianNetwork`` of a model.

    Every CPD becomes a ``TabularCPD`` with explicit state names; ``check_model()`` runs on
    every build.
    """
    from pgmpy.factors.discrete import TabularCPD
    from pgmpy.models import DiscreteBayesianNetwork

    names = model.states
    network = DiscreteBayesianNetwork(model.edges)
    network.add_nodes_from(names_in(model))
    for field, variable, parents in model.STRUCTURE:
        values = getattr(model, field)
        network.add_cpds(
            TabularCPD(
                variable,
                len(names[variable]),
                values.reshape(len(names[variable]), -1),
                evidence=list(parents) or None,
                evidence_card=[len(names[p]) for p in parents] or None,
                state_names={v: list(names[v]) for v in (variable, *parents)},
            )
        )
    network.check_model()
    return network


def patient_network(model: PatientModel):
    """The pgmpy patient network of Fig. 5a."""
    return to_network(model)


def therapist_network(model: TherapistModel):
    """The pgmpy therapist network of Fig. 5b."""
    return to_network(model)


def names_in(model: _Network) -> list[str]:
    return [variable for _, variable, _ in model.STRUCTURE]


def from_network(network, kind: type[M], source: str = "network") -> M:
    """Read a model of class ``kind`` back from a pgmpy network (e.g. one read from BIF).

    The network must have exactly the structure of ``kind`` and the project's state names
    (PA, ES as in Table 2; TAB ``lev_0..``; ATT ``att_1..``); their order may differ from ours
    and is mapped by name.
    """
    expected_nodes = set(names_in(kind.uniform(2, 1)))
    nodes = set(network.nodes())
    if nodes != expected_nodes:
        raise ValueError(
            f"{source} must have the variables {sorted(expected_nodes)} of the "
            f"{kind.__name__.removesuffix('Model').lower()} network, got {sorted(nodes)}"
        )
    expected_edges = set(kind.uniform(2, 1).edges)
    if set(network.edges()) != expected_edges:
        raise ValueError(
            f"{source} must have the edges {sorted(expected_edges)}, got {sorted(network.edges())}"
        )
    states = {v: _states_of(network, v, source) for v in nodes}
    n_levels, max_attempts = _dimensions(states, source)
    wanted = kind.uniform(n_levels, max_attempts).states
    arrays = {}
    for field, variable, parents in kind.STRUCTURE:
        cpd = network.get_cpds(variable)
        if cpd is None:
            raise ValueError(f"{source} has no CPD for {variable}")
        arrays[field] = _cpd_array(cpd, variable, parents, wanted)
    try:
        return kind(**arrays)
    except ValueError as err:
        raise ValueError(f"{source}: {err}") from None


def save_bif(model: _Network, path: str | os.PathLike) -> Path:
    """Write a model's network as a BIF file, atomically."""
    from pgmpy.readwrite import BIFWriter

    network = to_network(model)
    return write_atomic(path, lambda tmp: BIFWriter(network).write(str(tmp)))


_BIF_LOCK = threading.Lock()
"""One file at a time through the shared grammars of :func:`_bif_reader`."""


@functools.cache
def _bif_reader() -> type:
    """pgmpy's ``BIFReader`` with its pyparsing grammars built once per process.

    pgmpy builds its two grammars anew for every file it reads, and one of their words
    (``Word(pp.unicode.alphanums + ...)``) collapses all of Unicode's letters and digits into
    character ranges: about half a second per file, 95% of reading one of this package's
    networks, paid on every resumed run and every patient the app opens. A grammar keeps no state
    between parses (pgmpy turns on no packrat cache), so one copy serves every file; the parsing
    is pgmpy's own, unchanged (a test compares both readers on every bundled file).
    """
    from pgmpy.readwrite import BIFReader

    class SharedGrammarBIFReader(BIFReader):
        variable_grammar = None
        probability_grammar = None

        def get_variable_grammar(self):
            cls = type(self)
            if cls.variable_grammar is None:
                cls.variable_grammar = super().get_variable_grammar()
            return cls.variable_grammar

        def get_probability_grammar(self):
            cls = type(self)
            if cls.probability_grammar is None:
                cls.probability_grammar = super().get_probability_grammar()
            return cls.probability_grammar

    return SharedGrammarBIFReader


def load_bif(path: str | os.PathLike, kind: type[M]) -> M:
    """Read a BIF file written by :func:`save_bif` (or any tool) as a model of class ``kind``."""
    path = Path(path)
    source = f"BIF file {str(path)!r}"
    if not path.is_file():
        raise ValueError(f"{source} does not exist")
    reader = _bif_reader()
    try:
        with warnings.catch_warnings(), _BIF_LOCK:
            warnings.simplefilter("ignore")
            network = reader(str(path)).get_model()
    except Exception as err:  # pgmpy raises a variety of parser errors
        raise ValueError(f"{source} could not be parsed as BIF: {err}") from None
    return from_network(network, kind, source)


def load_patient_bif(path: str | os.PathLike) -> PatientModel:
    return load_bif(path, PatientModel)


def load_therapist_bif(path: str | os.PathLike) -> TherapistModel:
    return load_bif(path, TherapistModel)


def _states_of(network, variable: str, source: str) -> list[str]:
    cpd = network.get_cpds(variable)
    if cpd is None:
        raise ValueError(f"{source} has no CPD for {variable}")
    return [str(s) for s in cpd.state_names[variable]]


def _dimensions(states: dict[str, list[str]], source: str) -> tuple[int, int]:
    checks = {PA: list(PA_NAMES), ES: list(ES_NAMES)}
    for variable, names in checks.items():
        if variable in states and sorted(states[variable]) != sorted(names):
            raise ValueError(
                f"{source}: {variable} must have the states {names}, got {states[variable]}"
            )
    n_levels = max_attempts = None
    if TAB in states:
        n_levels = len(states[TAB])
        if sorted(states[TAB]) != sorted(f"lev_{k}" for k in range(n_levels)):
            raise ValueError(
                f"{source}: TAB states must be lev_0..lev_{n_levels - 1}, got {states[TAB]}"
            )
    if ATT in states:
        max_attempts = len(states[ATT])
        if sorted(states[ATT]) != sorted(f"att_{k}" for k in range(1, max_attempts + 1)):
            raise ValueError(
                f"{source}: ATT states must be att_1..att_{max_attempts}, got {states[ATT]}"
            )
    return n_levels, max_attempts


def _cpd_array(cpd, variable: str, parents: tuple[str, ...], wanted: dict) -> np.ndarray:
    """The CPD as ``(|X|, |Y1|, ...)`` in our parent order and state order."""
    order = list(cpd.variables)  # pgmpy: child first, then evidence (last varies fastest)
    cards = [len(cpd.state_names[v]) for v in order]
    values = np.asarray(cpd.get_values(), dtype=np.float64).reshape(cards)
    values = np.transpose(values, [order.index(v) for v in (variable, *parents)])
    for axis, v in enumerate((variable, *parents)):
        have = [str(s) for s in cpd.state_names[v]]
        values = np.take(values, [have.index(name) for name in wanted[v]], axis=axis)
    return values
