"""A sweep's spec: job kinds, grids of their parameters and the seeds, read from TOML.

The common case, one kind and one grid (every key but ``kind`` is optional)::

    kind = "study-replication"        # a registered job kind, or "package.module:ATTRIBUTE"
    description = "epsilon x update"  # free text
    replications = 20                 # seeds 0..19; or: seeds = [0, 1, 2]  (default [0])

    [params]                          # fixed for every cell
    sessions = 6

    [grid]                            # every combination of these lists is a setting
    epsilon = [0.3, 0.5]
    update = ["blend", "dirichlet"]

    [summary]                         # optional
    group_by = ["epsilon"]            # default: every grid parameter (and a block's fixed
                                      # parameters where blocks differ in them)
    metrics = ["mean_attempts_robot_sessions"]   # default: every numeric result column

A grid may instead be several blocks, ``[[grid]]``, whose settings are the union of each
block's combinations (e.g. IRL methods with demonstration budgets, RL methods with step
budgets). Besides its lists of values, a block may set its own ``kind`` (a string; default the
top-level ``kind``), ``seeds`` or ``replications`` (default the top-level ones) and a
``[grid.params]`` table (fixed parameters of that block, over the top-level ``[params]``)::

    [[grid]]
    kind = "benchmark-cell"
    method = ["mce_irl"]
    budget = [10, 30]
    [grid.params]
    irl_max_iterations = 200

A cell is one setting x one seed. Cells are numbered block by block, the combinations in the
order the keys are written (the last key fastest) and the seeds fastest of all; ``cell_id`` is
that number. A cell's parameters are its kind's defaults, overridden by the top-level
``[params]``, then the block's ``params``, then the cell's grid values. Every name and value is
checked against the kind before anything runs: an unknown kind, an unknown parameter, a value of
the wrong type or a value the job refuses each give a ``ValueError`` naming the field and the
value.
"""

from __future__ import annotations

import dataclasses
import hashlib
import itertools
import json
import math
import os
import tomllib
from collections.abc import Collection
from pathlib import Path
from typing import Any

from caresser_gym.records.io import read_text
from caresser_gym.sweep.kinds import JobKind, get_kind

TOP_LEVEL_KEYS = ("kind", "description", "seeds", "replications", "params", "grid", "summary")
BLOCK_KEYS = ("kind", "seeds", "replications", "params")
"""Keys of a grid block that are not parameters."""
SUMMARY_KEYS = ("group_by", "metrics")
MAX_CELLS = 100_000
"""The most cells a spec may have: every cell (its parameters, about 3 KB) is held in memory
while the sweep runs, so this keeps a sweep's driver under about 300 MB and its checks to
seconds. The published benchmark grids have 2,310 and 3,420 cells."""


@dataclasses.dataclass(frozen=True)
class Cell:
    """One cell of a sweep.

    Attributes:
      id: its number (``cell_id``), which orders ``results.csv``.
      kind: its job kind.
      setting: its grid values (``results.csv``'s parameter columns).
      seed: its seed.
      params: every parameter the job receives (defaults, fixed parameters and ``setting``).
    """

    id: int
    kind: str
    setting: dict[str, Any]
    seed: int
    params: dict[str, Any]

    def in_folder(self, folder: str | os.PathLike) -> Cell:
        """The cell as a worker runs it from the sweep directory ``folder``: each relative
        path parameter (:attr:`Parameter.path <caresser_gym.sweep.kinds.Parameter.path>`)
        made absolute against ``folder``. The spec and its hash keep the relative path, so a
        moved, copied or restored directory is the same sweep."""
        job, base = get_kind(self.kind), Path(folder).resolve()
        params = dict(self.params)
        for name, value in params.items():
            parameter = job.parameters.get(name)
            if parameter is not None and parameter.path and value and not os.path.isabs(value):
                params[name] = str(base / value)
        return dataclasses.replace(self, params=params)


@dataclasses.dataclass(frozen=True)
class Block:
    """One grid block: a kind, its fixed parameters, the lists to combine, the seeds."""

    kind: str
    params: dict[str, Any]
    grid: dict[str, tuple[Any, ...]]
    seeds: tuple[int, ...]

    @property
    def job(self) -> JobKind:
        return get_kind(self.kind)


@dataclasses.dataclass(frozen=True)
class SweepSpec:
    """A validated sweep spec (see the module docstring for the TOML format).

    Attributes:
      blocks: the grid blocks, in order.
      group_by: the summary's grouping parameters.
      metrics: the summary's result columns (None: every numeric one).
      description: free text.
    """

    blocks: tuple[Block, ...]
    group_by: tuple[str, ...]
    metrics: tuple[str, ...] | None = None
    description: str = ""

    @property
    def kinds(self) -> tuple[str, ...]:
        """The job kinds of the blocks, each once."""
        return tuple(dict.fromkeys(block.kind for block in self.blocks))

    @property
    def grid_names(self) -> tuple[str, ...]:
        """The varying parameters, in the order they first appear in the grid."""
        return tuple(dict.fromkeys(name for block in self.blocks for name in block.grid))

    @property
    def block_names(self) -> tuple[str, ...]:
        """Fixed parameters (outside the grid) whose values differ between blocks of one kind.

        Cells of two such blocks can have the same grid values and still be different settings
        (e.g. two blocks of ``budget = [10]`` at two ``irl_max_iterations``): ``results.csv``
        holds only the grid's columns, so these are what tell them apart.
        """
        varying = self.grid_names
        names: dict[str, None] = {}
        for kind in self.kinds:
            blocks = [b for b in self.blocks if b.kind == kind]
            fixed = [b.job.defaults() | b.params for b in blocks]
            for name in dict.fromkeys(n for params in fixed for n in params):
                values = {json.dumps(params.get(name), sort_keys=True) for params in fixed}
                if name not in varying and len(values) > 1:
                    names[name] = None
        return tuple(names)

    @property
    def title(self) -> str:
        return " + ".join(self.kinds) + (f" ({self.description})" if self.description else "")

    def cells(self) -> list[Cell]:
        """Every cell, in ``cell_id`` order."""
        cells = []
        for block in self.blocks:
            base = block.job.defaults() | block.params
            names = list(block.grid)
            for values in itertools.product(*(block.grid[n] for n in names)):
                setting = dict(zip(names, values, strict=True))
                for seed in block.seeds:
                    cells.append(Cell(len(cells), block.kind, setting, seed, base | setting))
        return cells

    def identity(self, *, keep: Collection[str] = ()) -> dict[str, Any]:
        """What defines the cells: per block the kind, its parameters' defaults (but those of
        parameters added later, ``Parameter.in_identity``), the fixed parameters, the grid and
        the seeds (not the description or the summary settings).

        Args:
          keep: parameters added later whose defaults are kept all the same: the identity a
            sweep recorded while they still counted in it (see :meth:`recorded_hashes`).
        """
        blocks = []
        for block in self.blocks:
            defaults = block.job.defaults()
            kept = sorted(k for k in defaults if block.job.parameters[k].in_identity or k in keep)
            blocks.append(
                {
                    "kind": block.kind,
                    "defaults": {k: defaults[k] for k in kept},
                    "params": block.params,
                    "grid": {k: list(v) for k, v in block.grid.items()},
                    "seeds": list(block.seeds),
                }
            )
        return {"blocks": blocks}

    def sha256(self, *, keep: Collection[str] = ()) -> str:
        """The hash of :meth:`identity`: a sweep directory holds the cells of one hash."""
        text = json.dumps(self.identity(keep=keep), separators=(",", ":"), allow_nan=True)
        return hashlib.sha256(text.encode()).hexdigest()

    def recorded_hashes(self) -> list[str]:
        """The hashes a directory of these cells may carry: :meth:`sha256` first, then the
        hash with the defaults of each subset of the parameters that left the identity (a
        sweep recorded while they still counted in it: the same cells, in more words). Those
        parameters are a handful (two among the built-in kinds), so the subsets are few."""
        later = sorted(
            {
                name
                for block in self.blocks
                for name, parameter in block.job.parameters.items()
                if not parameter.in_identity and not parameter.required
            }
        )
        return [
            self.sha256(keep=subset)
            for size in range(len(later) + 1)
            for subset in itertools.combinations(later, size)
        ]

    def to_dict(self) -> dict[str, Any]:
        """The spec as TOML-like tables that :func:`parse_spec` reads back to this spec."""
        grid = []
        for block in self.blocks:
            entry: dict[str, Any] = {"kind": block.kind, "seeds": list(block.seeds)}
            if block.params:
                entry["params"] = dict(block.params)
            grid.append(entry | {k: list(v) for k, v in block.grid.items()})
        data: dict[str, Any] = {"description": self.description} if self.description else {}
        data["grid"] = grid
        data["summary"] = {"group_by": list(self.group_by)}
        if self.metrics is not None:
            data["summary"]["metrics"] = list(self.metrics)
        return data


def _fail(where: str, message: str) -> ValueError:
    return ValueError(f"{where}: {message}")


def _seeds(data: dict[str, Any], where: str, label: str, default: tuple[int, ...]):
    if "seeds" in data and "replications" in data:
        raise _fail(where, f"give {label}seeds or {label}replications, not both")
    if "replications" in data:
        count = data["replications"]
        if isinstance(count, bool) or not isinstance(count, int) or not 1 <= count <= MAX_CELLS:
            raise _fail(
                where, f"{label}replications must be an integer in 1..{MAX_CELLS}, got {count!r}"
            )
        return tuple(range(count))
    if "seeds" not in data:
        return default
    seeds = data["seeds"]
    if not isinstance(seeds, list) or not 1 <= len(seeds) <= MAX_CELLS:
        raise _fail(
            where, f"{label}seeds must be a list of 1..{MAX_CELLS} integers, got {_short(seeds)}"
        )
    for i, seed in enumerate(seeds):
        if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
            raise _fail(where, f"{label}seeds[{i}] must be an integer >= 0, got {seed!r}")
    if len(set(seeds)) != len(seeds):
        raise _fail(where, f"{label}seeds must be distinct, got {seeds!r}")
    return tuple(seeds)


def _short(value: Any, limit: int = 200) -> str:
    """``repr(value)``, cut to ``limit`` characters (a message stays one readable line)."""
    text = repr(value)
    return text if len(text) <= limit else text[: limit - 3] + "..."


def _kind(name: Any, where: str, label: str) -> JobKind:
    try:
        return get_kind(name)
    except ValueError as err:
        raise _fail(where, f"{label}{err}") from None


def _params(table: Any, job: JobKind, where: str, label: str) -> dict[str, Any]:
    if not isinstance(table, dict):
        raise _fail(where, f"{label} must be a table, got {table!r}")
    return {
        name: _parameter(job, name, where, label).coerce(value, f"{where}: {label}.{name}")
        for name, value in table.items()
    }


def _parameter(job: JobKind, name: str, where: str, table: str):
    if name not in job.parameters:
        raise _fail(
            where,
            f"{table}.{name} is not a parameter of kind {job.name!r}; "
            f"its parameters: {sorted(job.parameters)}",
        )
    return job.parameters[name]


def _block(
    block: Any, label: str, where: str, top: dict[str, Any], seeds: tuple[int, ...]
) -> Block:
    if not isinstance(block, dict):
        raise _fail(where, f"{label} must be a table of lists, got {block!r}")
    if "kind" not in block and "kind" not in top:
        raise _fail(where, "'kind' is missing: name a job kind (caresser sweep --kinds lists them)")
    kind_name = block.get("kind", top.get("kind"))
    job = _kind(kind_name, where, f"{label}.kind: " if "kind" in block else "")
    params = _params(top.get("params", {}), job, where, "params")
    params |= _params(block.get("params", {}), job, where, f"{label}.params")
    grid = {}
    for name, values in block.items():
        if name in BLOCK_KEYS:
            continue
        parameter = _parameter(job, name, where, label)
        if not isinstance(values, list) or not 1 <= len(values) <= MAX_CELLS:
            raise _fail(
                where,
                f"{label}.{name} must be a list of 1..{MAX_CELLS} values, got {_short(values)}",
            )
        coerced = tuple(
            parameter.coerce(v, f"{where}: {label}.{name}[{i}]") for i, v in enumerate(values)
        )
        if len(set(coerced)) != len(coerced):
            raise _fail(where, f"{label}.{name} repeats a value: {_short(values)}")
        grid[name] = coerced
    both = [n for n in grid if n in params]
    if both:
        raise _fail(where, f"{both} set both as fixed parameters and in {label}")
    missing = [n for n, p in job.parameters.items() if p.required and n not in params | grid]
    if missing:
        raise _fail(
            where, f"kind {job.name!r} needs parameter(s) {missing}: set them in params or grid"
        )
    return Block(kind_name, params, grid, _seeds(block, where, f"{label}.", seeds))


def parse_spec(data: dict[str, Any], *, source: str = "spec") -> SweepSpec:
    """Validate a spec given as a dictionary (the tables of the TOML file).

    Args:
      data: the spec's tables.
      source: how messages name the spec (its file name).

    Raises:
      ValueError: a missing or unknown key, an unknown kind or parameter, a value of the wrong
        type, a duplicated cell or a value the job refuses; the message names the field and the
        value.
    """
    where = source
    if not isinstance(data, dict):
        raise _fail(where, f"a spec is a table, got {type(data).__name__}")
    unknown = [k for k in data if k not in TOP_LEVEL_KEYS]
    if unknown:
        raise _fail(where, f"unknown key(s) {unknown}; a spec has {list(TOP_LEVEL_KEYS)}")
    if "kind" in data:
        _kind(data["kind"], where, "")
    description = data.get("description", "")
    if not isinstance(description, str):
        raise _fail(where, f"description must be a string, got {description!r}")
    seeds = _seeds(data, where, "", (0,))
    grid = data.get("grid", {})
    if isinstance(grid, dict):
        blocks = (_block(grid, "grid", where, data, seeds),)
    elif isinstance(grid, list) and grid:
        blocks = tuple(_block(b, f"grid[{i}]", where, data, seeds) for i, b in enumerate(grid))
    else:
        raise _fail(where, f"grid must be a table of lists or a list of tables, got {grid!r}")

    summary = data.get("summary", {})
    if not isinstance(summary, dict) or any(k not in SUMMARY_KEYS for k in summary):
        raise _fail(where, f"summary must be a table with keys from {list(SUMMARY_KEYS)}")
    names = list(dict.fromkeys(n for block in blocks for n in block.grid))
    group_by = summary.get("group_by", names)
    if not isinstance(group_by, list) or any(g not in names for g in group_by):
        raise _fail(
            where, f"summary.group_by must list grid parameters from {names}, got {group_by!r}"
        )
    metrics = summary.get("metrics")
    if metrics is not None and (
        not isinstance(metrics, list) or not metrics or not all(isinstance(m, str) for m in metrics)
    ):
        raise _fail(where, f"summary.metrics must be a non-empty list of names, got {metrics!r}")

    # Counted before any cell is made: a grid of 10**9 cells is refused in microseconds.
    sizes = [math.prod(len(v) for v in b.grid.values()) * len(b.seeds) for b in blocks]
    if sum(sizes) > MAX_CELLS:
        raise _fail(
            where,
            f"the spec has {sum(sizes)} cells (settings x seeds, blocks {sizes}); a sweep has "
            f"at most {MAX_CELLS}: split it into several sweeps",
        )
    spec = SweepSpec(
        blocks=blocks,
        group_by=tuple(group_by),
        metrics=None if metrics is None else tuple(metrics),
        description=description,
    )
    _check_cells(spec, where)
    return spec


def _check_cells(spec: SweepSpec, where: str) -> None:
    """Every setting once, and every setting accepted by its kind's check."""
    seen: dict[tuple, int] = {}
    checked: set[tuple] = set()
    for cell in spec.cells():
        key = (cell.kind, cell.seed, *sorted(cell.params.items()))
        if key in seen:
            raise _fail(
                where,
                f"the setting {cell.setting} with seed {cell.seed} appears twice in the grid "
                f"(cells {seen[key]} and {cell.id})",
            )
        seen[key] = cell.id
        job = get_kind(cell.kind)
        if job.check is None or key[2:] in checked:
            continue
        checked.add(key[2:])
        try:
            job.check(dict(cell.params))
        except (ValueError, TypeError) as err:
            raise _fail(where, f"cell {cell.id} ({cell.kind}, {cell.setting}): {err}") from None


def read_spec(path: str | os.PathLike) -> tuple[SweepSpec, str]:
    """Read and validate a TOML spec (see :func:`parse_spec`); returns it with its text.

    Raises:
      ValueError: the file cannot be read, is not UTF-8 text, is not TOML, or is not a valid
        spec; the message names the file.
    """
    path = Path(path)
    text = read_text(path, f"spec {str(path)!r}")
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as err:
        raise ValueError(f"spec {str(path)!r} is not valid TOML: {err}") from None
    return parse_spec(data, source=str(path)), text


def load_spec(path: str | os.PathLike) -> SweepSpec:
    """Read and validate a TOML spec (see :func:`read_spec`)."""
    return read_spec(path)[0]


__all__ = ["MAX_CELLS", "Block", "Cell", "SweepSpec", "load_spec", "parse_spec", "read_spec"]
