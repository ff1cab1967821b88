"""The hostile-input harness: every reproducer of issues 10 and 23 and a few hundred generated
bad inputs, through the CLI, the readers and the env, each outcome classified. Issue 23 added
the categories sweep specs, sweep folders (an edited ``results.csv`` or marker), study and
benchmark folders (a user's files, a stray marker, ``--out ""``, a malformed ``study.json``),
integer options (every integer option of every command) and env arguments (the Python API,
where a bad kind is a one-line TypeError and a bad value a ValueError).

Run it from the repository root (it takes a few minutes; ``--quick`` skips the subprocess
trials and generates fewer inputs)::

    python tests/hostile/harness.py [--quick] [--seed 0] [--out hostile.md]

It prints one row per category::

    category | inputs tried | clear error | traceback | silently accepted | data lost

* clear error: the command exits non-zero with exactly one line ``caresser CMD: error: ...``
  (or ``... interrupted ...`` with exit 130) that names the file or flag, or the Python reader
  raises a one-line ``ValueError`` naming the file (a setting's name, for the API);
  for the interruption rows, the documented outcome (exit 130 and the resume hint; a second
  run refused naming the first; a killed run resumed to the bytes of an uninterrupted one).
* traceback: any other exception, or a traceback printed.
* silently accepted: exit 0 (or a value returned) for an input that is invalid by construction.
* data lost: a file that existed before (the user's, or a run's) changed or disappeared.

A non-zero exit whose message is not one line naming the file or flag is listed below the
table as unclear (and makes the harness fail). Every generated input is invalid by
construction (a repeated key, a wrong type where the schema has none, a number out of range,
a broken sequence ...), so no valid input is counted. The exit status is 0 only if the last
three columns and the unclear count are all zero.
"""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import io
import json
import os
import random
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT))

from caresser_gym.cli import main  # noqa: E402
from caresser_gym.patients.profile import default_patient_dir  # noqa: E402

REF_SESSIONS = 2
"""Robot sessions of the reference run that tampered copies resume."""
TINY = ["--epochs", "1", "--runs", "5", "--irl-iterations", "20", "--no-plots", "--quiet"]
OUTCOMES = ("clear error", "traceback", "silently accepted", "data lost")


@dataclasses.dataclass
class Tally:
    tried: int = 0
    counts: dict[str, int] = dataclasses.field(default_factory=lambda: dict.fromkeys(OUTCOMES, 0))
    problems: list[str] = dataclasses.field(default_factory=list)


class Harness:
    def __init__(self, work: Path, rng: random.Random, quick: bool) -> None:
        self.work, self.rng, self.quick = work, rng, quick
        self.tallies: dict[str, Tally] = {}
        self.unclear: list[str] = []
        self._n = 0

    def folder(self, name: str = "case") -> Path:
        self._n += 1
        path = self.work / f"{self._n:05d}-{name}"
        path.mkdir(parents=True)
        return path

    def record(self, category: str, outcome: str, what: str, detail: str = "") -> None:
        tally = self.tallies.setdefault(category, Tally())
        tally.tried += 1
        if outcome == "unclear":
            self.unclear.append(f"{category}: {what}: {detail}")
            return
        tally.counts[outcome] += 1
        if outcome != "clear error":
            tally.problems.append(f"{what}: {outcome}: {detail}"[:400])

    # --- the two ways in --------------------------------------------------------------------

    def cli(
        self,
        category: str,
        argv: list[str],
        names: str,
        *,
        protect: list[Path] = (),
        cwd: Path | None = None,
        what: str | None = None,
    ) -> None:
        """Run ``caresser ARGV`` in this process; ``names`` must appear in the error line."""
        before = snapshot(protect)
        out, err = io.StringIO(), io.StringIO()
        outcome, detail = None, ""
        with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err), chdir(cwd):
            try:
                code = main(argv)
            except SystemExit as exit_:
                code = exit_.code
            except BaseException as exc:
                outcome, detail = "traceback", f"{type(exc).__name__}: {exc}"[:300]
        if outcome is None:
            outcome, detail = classify_cli(code, err.getvalue(), names)
        if snapshot(protect) != before:
            outcome, detail = "data lost", f"{detail}; protected files changed"
        self.record(category, outcome, what or " ".join(argv), detail)

    def reader(
        self, category: str, read: Callable[[], Any], names: str, *, what: str, protect=()
    ) -> None:
        """Call a reader; it must raise a one-line ValueError whose message has ``names``."""
        before = snapshot(protect)
        try:
            read()
            outcome, detail = "silently accepted", "returned a value"
        except ValueError as exc:
            message = str(exc)
            clear = "\n" not in message and names in message and len(message) < 2000
            outcome, detail = ("clear error" if clear else "unclear"), message[:300]
        except BaseException as exc:
            outcome, detail = "traceback", f"{type(exc).__name__}: {exc}"[:300]
        if snapshot(protect) != before:
            outcome = "data lost"
        self.record(category, outcome, what, detail)

    def api(self, category: str, call: Callable[[], Any], names: str, *, what: str) -> None:
        """Call the Python API; it must raise one ValueError (a bad value) or TypeError (a bad
        kind) in one line that names ``names`` (the argument)."""
        try:
            call()
            outcome, detail = "silently accepted", "returned a value"
        except (ValueError, TypeError) as exc:
            message = str(exc)
            clear = "\n" not in message and names in message and len(message) < 2000
            outcome, detail = ("clear error" if clear else "unclear"), message[:300]
        except BaseException as exc:
            outcome, detail = "traceback", f"{type(exc).__name__}: {exc}"[:300]
        self.record(category, outcome, what, detail)

    def table(self) -> str:
        lines = [
            "| category | inputs tried | clear error | traceback | silently accepted | data lost |",
            "|---|---|---|---|---|---|",
        ]
        total = Tally()
        for category, tally in self.tallies.items():
            lines.append(
                f"| {category} | {tally.tried} | "
                + " | ".join(str(tally.counts[o]) for o in OUTCOMES)
                + " |"
            )
            total.tried += tally.tried
            for o in OUTCOMES:
                total.counts[o] += tally.counts[o]
        lines.append(
            f"| **all** | **{total.tried}** | "
            + " | ".join(f"**{total.counts[o]}**" for o in OUTCOMES)
            + " |"
        )
        lines.append("")
        lines.append(
            f"unclear errors (non-zero exit, not one line naming the file or flag): {len(self.unclear)}"
        )
        for category, tally in self.tallies.items():
            lines += [f"- {category}: {p}" for p in tally.problems]
        lines += [f"- unclear: {u}" for u in self.unclear]
        return "\n".join(lines) + "\n"

    def failed(self) -> bool:
        bad = sum(t.counts[o] for t in self.tallies.values() for o in OUTCOMES[1:])
        return bool(bad or self.unclear)


def classify_cli(code: Any, stderr: str, names: str) -> tuple[str, str]:
    if "Traceback" in stderr:
        return "traceback", stderr[-300:]
    if code == 0:
        return "silently accepted", "exit 0"
    lines = [line for line in stderr.splitlines() if line.startswith("caresser ")]
    line = lines[-1] if lines else stderr.strip()[-300:]
    one = len(lines) == 1 and (": error: " in line or ": interrupted" in line)
    if isinstance(code, int) and code != 0 and one and names in line:
        return "clear error", line
    return "unclear", f"exit {code}: {line}"


def snapshot(paths) -> dict[str, bytes | None]:
    out: dict[str, bytes | None] = {}
    for path in paths:
        path = Path(path)
        if path.is_dir():
            for p in sorted(path.rglob("*")):
                if p.is_file() and p.name != ".lock" and not p.name.endswith(".tmp"):
                    out[str(p)] = p.read_bytes()
            out[str(path)] = b"<dir>"
        else:
            out[str(path)] = path.read_bytes() if path.is_file() else None
    return out


@contextlib.contextmanager
def chdir(path: Path | None):
    if path is None:
        yield
        return
    old = os.getcwd()
    os.chdir(path)
    try:
        yield
    finally:
        os.chdir(old)


def copy_run(run: Path, folder: Path) -> Path:
    target = folder / "run"
    shutil.copytree(run, target)
    return target


# --- inputs invalid by construction ----------------------------------------------------------


def leaves(document: Any, prefix: tuple = ()) -> list[tuple]:
    """Paths of the scalar leaves of a JSON document."""
    if isinstance(document, dict):
        return [p for k, v in document.items() for p in leaves(v, (*prefix, k))]
    if isinstance(document, list):
        return [p for i, v in enumerate(document) for p in leaves(v, (*prefix, i))]
    return [prefix]


def objects(document: Any, prefix: tuple = ()) -> list[tuple]:
    """Paths of the objects of a JSON document (the root included)."""
    out = [prefix] if isinstance(document, dict) else []
    if isinstance(document, dict):
        for k, v in document.items():
            out += objects(v, (*prefix, k))
    elif isinstance(document, list):
        for i, v in enumerate(document):
            out += objects(v, (*prefix, i))
    return out


def at(document: Any, path: tuple) -> Any:
    for key in path:
        document = document[key]
    return document


def schema_optional(name: str) -> frozenset:
    """The property names that an object of the shipped schema ``name`` does not require: a
    reader accepts a document without them (earlier versions' files), so they are never dropped."""
    from caresser_gym.records.io import schema_path

    names: set[str] = set()

    def walk(node: Any) -> None:
        if isinstance(node, dict):
            names.update(set(node.get("properties", {})) - set(node.get("required", [])))
            for value in node.values():
                walk(value)
        elif isinstance(node, list):
            for value in node:
                walk(value)

    walk(json.loads(schema_path(name).read_text()))
    return frozenset(names)


def bad_json(
    valid: dict, rng: random.Random, *, optional: frozenset = frozenset()
) -> tuple[str, str]:
    """(text, how) of a document that no strict reader may accept (``optional``: keys that
    may be left out, so never dropped)."""
    doc = json.loads(json.dumps(valid))
    how = rng.choice(
        [
            "truncate",
            "repeat-key",
            "non-finite",
            "huge-int",
            "deep",
            "retype",
            "unknown-key",
            "drop-key",
        ]
    )
    text = json.dumps(doc)
    if how == "truncate":
        return text[: rng.randrange(1, len(text) - 1)], how
    if how == "repeat-key":
        path = rng.choice(objects(doc))
        obj = at(doc, path)
        key = rng.choice(list(obj))
        inner = json.dumps(obj)
        dup = "{" + json.dumps(key) + ": " + json.dumps(obj[key]) + ", " + inner[1:]
        return text.replace(inner, dup, 1), how
    numbers = [p for p in leaves(doc) if type(at(doc, p)) in (int, float)]
    if how in ("non-finite", "huge-int") and numbers:
        path = rng.choice(numbers)
        marker = "__HOSTILE__"
        at(doc, path[:-1])[path[-1]] = marker
        value = (
            rng.choice(["NaN", "Infinity", "-Infinity", "1e999"])
            if how == "non-finite"
            else "9" * rng.choice([20, 400, 5000])
        )
        return json.dumps(doc).replace(f'"{marker}"', value), how
    if how == "deep":
        depth = rng.choice([33, 100, 5000, 200_000])
        path = rng.choice(leaves(doc))
        marker = "__HOSTILE__"
        at(doc, path[:-1])[path[-1]] = marker
        return json.dumps(doc).replace(f'"{marker}"', "[" * depth + "]" * depth), how
    droppable = [(p, k) for p in objects(doc) for k in at(doc, p) if k not in optional]
    if how == "drop-key" and droppable:
        path, key = rng.choice(droppable)
        del at(doc, path)[key]
        return json.dumps(doc), how
    if how == "drop-key":
        return text[:-1], "truncate"
    if how == "unknown-key":
        path = rng.choice(objects(doc))
        at(doc, path)["hostile_" + str(rng.randrange(1000))] = rng.choice([1, "x", None, [1]])
        return json.dumps(doc), how
    # retype: a leaf replaced by a value of a type no schema here allows in its place
    path = rng.choice(leaves(doc))
    old = at(doc, path)
    choices = [[1, 2], {"a": 1}] + ([] if isinstance(old, str) else ["text"])
    choices += [] if isinstance(old, bool) else [True]
    at(doc, path[:-1])[path[-1]] = rng.choice(choices)
    return json.dumps(doc), "retype"


LOG_TEXT = (default_patient_dir() / "therapist_session_1.csv").read_text()


def bad_log(rng: random.Random, session: int | None = None) -> tuple[str, str]:
    """(text, how) of a session log that no strict reader may accept."""
    lines = LOG_TEXT.splitlines()
    if session is not None:
        lines = [lines[0]] + [f"{session}," + line.split(",", 1)[1] for line in lines[1:]]
    header = lines[0].split(",")
    rows = [line.split(",") for line in lines[1:]]
    how = rng.choice(
        [
            "int-cell",
            "time-range",
            "bin",
            "timeout-row",
            "dup-column",
            "drop-column",
            "header-only",
            "ragged",
            "sequence",
            "name",
            "blank-line",
            "binary",
        ]
    )
    r = rng.randrange(len(rows))
    if how == "int-cell":
        c = rng.choice([0, 1, 2, 4])
        rows[r][c] = rng.choice(
            ["\uff11", "\u0661", "0_1", " 1", "1 ", "+1", "1.0", "", "x", "1e3"]
        )
    elif how == "time-range":
        c = rng.choice([7, 8])
        rows[r][c] = rng.choice(["1e300", "-1", "nan", "inf", "-0.5", "\uff13", "1_0", "3601"])
        if c == 8 and rows[r][c] == "3601" and rows[r][6] == "timeout":
            rows[r][c] = "-1"
    elif how == "bin":
        r = next(i for i, row in enumerate(rows) if row[6] != "timeout")
        bins = {"fast": (7.0, 12.0), "medium": (1.0, 12.0), "slow": (1.0, 7.0)}
        rows[r][7] = str(rng.choice(bins[rows[r][6].split("_")[1]]))
    elif how == "timeout-row":
        r = next(i for i, row in enumerate(rows) if row[6] == "timeout")
        if rng.random() < 0.5:
            rows[r][8] = rng.choice(["0.5", "2.0"])
        else:
            rows[r][7] = rng.choice(["14.0", "15.5", "0"])
    elif how == "dup-column":
        c = rng.randrange(len(header))
        header.append(header[c])
        for row in rows:
            row.append(row[c])
    elif how == "drop-column":
        c = rng.randrange(len(header))
        del header[c]
        for row in rows:
            del row[c]
    elif how == "header-only":
        rows = []
    elif how == "ragged":
        rows[r] = rows[r][: rng.randrange(1, len(header))]
    elif how == "sequence":
        c = rng.choice([1, 2, 4])
        rows[r][c] = str(int(rows[r][c]) + rng.choice([1, 2, 5]))
    elif how == "name":
        c = rng.choice([3, 5, 6])
        rows[r][c] = rng.choice(["Beginning", "lev_9", "correct", "lev_1 ", "LEV_1", "wrong_quick"])
    elif how == "blank-line":
        return "\n".join([lines[0], *lines[1:3], "", *lines[3:]]) + "\n", how
    else:
        return "\xff\xfe" + LOG_TEXT[:20], how
    return "\n".join([",".join(header)] + [",".join(row) for row in rows]) + "\n", how


# --- the categories --------------------------------------------------------------------------


def small_run(h: Harness, sessions: int) -> Path:
    run = h.work / f"reference-run-{sessions}"
    if not run.exists():
        with contextlib.redirect_stdout(io.StringIO()):
            code = main(["run", "--out", str(run), "--sessions", str(sessions), *TINY])
        assert code == 0, "the reference run failed"
    return run


def destructive(h: Harness, run: Path) -> None:
    c = "destructive operations"
    f = h.folder("thesis")
    (f / "thesis.txt").write_text("keep")
    h.cli(c, ["run", "--out", str(f), "--fresh", *TINY], "--fresh", protect=[f])
    h.cli(c, ["run", "--out", str(f), *TINY], "--out", protect=[f])
    cwd = h.folder("cwd")
    (cwd / "notes.txt").write_text("keep")
    h.cli(c, ["run", "--out", "", "--fresh", *TINY], "--out", protect=[cwd], cwd=cwd)
    for argv, names in [
        (["--patient", "/nonexistent"], "--patient"),
        (["--threshold", "-1"], "--threshold"),
        (["--epochs", "0"], "--epochs"),
        (["--seed=-1"], "--seed"),
    ]:
        target = copy_run(run, h.folder("fresh"))
        h.cli(c, ["run", "--out", str(target), "--fresh", *TINY, *argv], names, protect=[target])
    target = copy_run(run, h.folder("other-settings"))
    h.cli(c, ["run", "--out", str(target), *TINY, "--sessions", "5"], str(target), protect=[target])
    foreign = h.folder("foreign")
    (foreign / "config.json").write_text('{"format": "mine/1", "lr": 0.1}')
    h.cli(c, ["run", "--out", str(foreign), "--fresh"], "--fresh", protect=[foreign])
    h.cli(
        c, ["cohort", "--out", str(f), "--mci", "1", "--mild-dementia", "0"], "--out", protect=[f]
    )
    h.cli(
        c,
        ["cohort", "--out", str(run), "--mci", "1", "--mild-dementia", "0"],
        "--out",
        protect=[run],
    )
    learned = h.folder("learned")
    (learned / "reward.csv").write_text("previous")
    (learned / "policy.json").write_text("previous")
    header = learned / "header.csv"
    header.write_text(LOG_TEXT.splitlines()[0] + "\n")
    h.cli(
        c,
        ["learn", "--episodes", str(header), "--out", str(learned)],
        "header.csv",
        protect=[learned],
    )
    h.cli(
        c,
        ["learn", "--episodes", str(learned), "--out", str(learned)],
        str(learned),
        protect=[learned],
    )
    episodes = learned / "episodes.csv"
    episodes.write_text("previous")
    bad = learned / "bad.json"
    bad.write_text("{")
    h.cli(
        c,
        ["simulate", "--patient", str(bad), "--out", str(episodes)],
        "bad.json",
        protect=[episodes],
    )
    from caresser_gym.records.lock import acquire

    target = copy_run(run, h.folder("held"))
    with acquire(target):
        h.cli(
            c,
            ["run", "--out", str(target), "--fresh", *TINY],
            "is locked by process",
            protect=[target],
        )


def output_paths(h: Harness) -> None:
    c = "output paths"
    f = h.folder("paths")
    a_file = f / "file"
    a_file.write_text("keep")
    a_dir = f / "dir"
    a_dir.mkdir()
    (a_dir / "x").write_text("keep")
    targets = [
        ("", "--out"),
        (str(a_file), "--out"),
        (str(a_file / "sub"), "--out"),
        ("/proc/caresser/out", "--out"),
        ("/sys/caresser", "--out"),
    ]
    for out, names in targets:
        for argv in (
            ["run", *TINY],
            ["cohort", "--mci", "1", "--mild-dementia", "0", *TINY],
            ["learn", "--episodes", str(a_file)],
        ):
            h.cli(c, [*argv, "--out", out], names, protect=[a_file, a_dir])
    for out in ["", str(a_dir), "/proc/caresser.csv", str(a_file / "x.csv")]:
        h.cli(c, ["simulate", "--episodes", "2", "--out", out], "--out", protect=[a_file, a_dir])
    h.cli(c, ["learn", "--episodes", str(a_dir)], str(a_dir), protect=[a_dir])
    h.cli(c, ["update", str(a_file), str(a_file)], str(a_file), protect=[a_file])
    h.cli(c, ["update", str(f / "nowhere"), str(a_file)], "nowhere")


NUMERIC = {
    "run": {
        "--sessions": "-1",
        "--epochs": "0",
        "--runs": "0",
        "--epsilon": "1.5",
        "--threshold": "-1",
        "--alpha": "1.5",
        "--discount": "1.5",
        "--temperature": "0",
        "--irl-iterations": "0",
        "--seed": "-1",
    },
    "cohort": {
        "--mci": "-1",
        "--mild-dementia": "-1",
        "--sessions": "1",
        "--epochs": "0",
        "--alpha": "-0.1",
        "--seed": "-1",
    },
    "simulate": {"--episodes": "0", "--epsilon": "2", "--seed": "-1"},
    "learn": {"--discount": "0", "--temperature": "-1", "--irl-iterations": "-5", "--seed": "-1"},
}
MALFORMED = ["inf", "-inf", "nan", "1e999", "\u0663", "\uff13", "1_0", " 1", "", "0x10", "two"]


def settings(h: Harness) -> None:
    c = "settings (CLI)"
    f = h.folder("settings")
    log = f / "e.csv"
    log.write_text(LOG_TEXT)
    extra = {
        "learn": ["--episodes", str(log)],
        "simulate": ["--episodes", "2"],
        "run": TINY,
        "cohort": TINY,
    }
    for command, flags in NUMERIC.items():
        for flag, out_of_range in flags.items():
            values = [out_of_range, *h.rng.sample(MALFORMED, 3 if h.quick else len(MALFORMED))]
            for value in values:
                out = str(f / f"out-{h.rng.randrange(10**9)}") + (
                    ".csv" if command == "simulate" else ""
                )
                argv = [command, *extra[command], f"{flag}={value}", "--out", out]
                h.cli(c, argv, flag)
    h.cli(c, ["cohort", "--mci", "0", "--mild-dementia", "0", "--out", str(f / "c")], "--mci")
    c = "settings (Python API)"
    import gymnasium as gym

    import caresser_gym  # noqa: F401
    from caresser_gym.learning.policy import LearningConfig
    from caresser_gym.loop.caresser import CaresserConfig
    from caresser_gym.sim.goal import GoalConfig

    cases = [
        (
            "timeout",
            lambda v: gym.make("Caresser-v0", timeout=v),
            [float("inf"), float("nan"), -1.0, 0.0, "15", True],
        ),
        ("threshold", lambda v: CaresserConfig(threshold=v), [float("inf"), -1.0, "1", None]),
        ("alpha", lambda v: CaresserConfig(alpha=v), [float("nan"), 1.5, "0.6"]),
        ("sessions", lambda v: CaresserConfig(sessions=v), [-1, 2.0, True, 10**3 + 0.5]),
        ("therapist_update", lambda v: CaresserConfig(therapist_update=v), ["yes", 1, None]),
        ("temperature", lambda v: LearningConfig(temperature=v), [float("inf"), 0.0, -1.0]),
        ("discount", lambda v: LearningConfig(discount=v), [0.0, 1.5, float("nan")]),
        ("max_iterations", lambda v: LearningConfig(max_iterations=v), [0, 1.5, "500"]),
        ("epochs", lambda v: GoalConfig(epochs=v), [0, -1, 2.5, True]),
        ("epsilon", lambda v: GoalConfig(epsilon=v), [float("inf"), -0.1, 1.1]),
    ]
    for name, make, values in cases:
        for value in values:
            h.reader(c, lambda make=make, value=value: make(value), name, what=f"{name}={value!r}")
    from caresser_gym.studies.cohort import run_cohort

    for size, name in [
        ({"mci": 0, "mild_dementia": 0}, "mci + mild_dementia"),
        ({"mci": -1, "mild_dementia": 1}, "mci"),
        ({"mci": 1.5}, "mci"),
        ({"severe": 1}, "severe"),
    ]:
        h.reader(
            c,
            lambda size=size: run_cohort(f / "api-cohort", size=size),
            name,
            what=f"run_cohort(size={size})",
        )


def json_reader(
    h: Harness, category: str, valid: dict, name: str, read_cli, read_api, n: int, optional=()
) -> None:
    for _ in range(n):
        text, how = bad_json(valid, h.rng, optional=frozenset(optional))
        f = h.folder(category.split()[0])
        path = f / name
        path.write_text(text)
        cli_argv, protect = read_cli(f, path)
        if cli_argv is not None:
            h.cli(category, cli_argv, str(path.parent.name), protect=protect, what=f"{how} via CLI")
        h.reader(
            category,
            lambda path=path: read_api(path),
            str(path.parent.name),
            what=f"{how} via reader",
        )
    for special in ("directory", "empty", "binary"):
        f = h.folder(special)
        path = f / name
        if special == "directory":
            path.mkdir()
        else:
            path.write_bytes(b"" if special == "empty" else b"\xff\xfe\x00{")
        h.reader(category, lambda path=path: read_api(path), str(path.parent.name), what=special)


def questionnaires(h: Harness, n: int) -> None:
    from caresser_gym.bn.questionnaire import Questionnaire

    valid = json.loads((default_patient_dir() / "questionnaire.json").read_text())
    c = "questionnaire JSON"
    # The reproducers first.
    f = h.folder("q-repro")
    for label, text in [
        ("patient object", json.dumps(valid | {"patient": {"name": "x"}})),
        ("duplicate key", json.dumps(valid).replace('"att_1": ', '"att_1": 5, "att_1": ', 1)),
        ("deep nesting", "[" * 100_000 + "]" * 100_000),
        (
            "5000-digit score",
            json.dumps(
                valid | {"correct_at_attempt": valid["correct_at_attempt"] | {"att_1": "__5000__"}}
            ).replace('"__5000__"', "9" * 5000),
        ),
    ]:
        path = f / f"{label.replace(' ', '_')}.json"
        path.write_text(text)
        h.cli(
            c,
            ["simulate", "--patient", str(path), "--out", str(f / "x.csv")],
            path.name,
            what=label,
        )
        h.reader(c, lambda path=path: Questionnaire.load(path), path.name, what=label)

    def via_cli(folder, path):
        return ["simulate", "--patient", str(path), "--out", str(folder / "x.csv")], []

    optional = ("patient", "exercise", "rule", "digits")
    json_reader(h, c, valid, "questionnaire.json", via_cli, Questionnaire.load, n, optional)


def profiles(h: Harness, n: int, run: Path) -> None:
    from caresser_gym.patients.profile import load_profile_folder

    c = "profile JSON"
    step = run / "offline_to_policy_01"

    def via_cli(folder, path):
        for bif in ("patient.bif", "therapist.bif"):
            shutil.copy(step / bif, folder / bif)
        return ["simulate", "--patient", str(folder), "--out", str(folder / "x.csv")], []

    def read(path):
        for bif in ("patient.bif", "therapist.bif"):
            if not (path.parent / bif).exists():
                shutil.copy(step / bif, path.parent / bif)
        return load_profile_folder(path.parent)

    valid = {"rule": "sort_descending_odd", "digits": 3, "name": "p"}
    json_reader(h, c, valid, "profile.json", via_cli, read, n, optional=("rule", "digits", "name"))


def policies(h: Harness, n: int, run: Path) -> None:
    from caresser_gym.learning.policy import Policy

    c = "policy JSON"
    last = sorted(run.glob("session_*"))[-1]
    valid = json.loads((last / "policy.json").read_text())
    # Reproducers: a repeated state, a fractional state, n_states as a string, contradictions.
    variants = []
    doc = json.loads(json.dumps(valid))
    doc["states"][3] = dict(doc["states"][4])
    variants.append(("repeated state", doc))
    for label, edit in [
        ("state 0.7", lambda d: d["states"][0].__setitem__("state", 0.7)),
        ('n_states "61"', lambda d: d.__setitem__("n_states", "61")),
        ("n_levels contradicts", lambda d: d.__setitem__("n_levels", 6)),
        (
            "level contradicts",
            lambda d: d["states"][10].__setitem__("level", (d["states"][10]["level"] + 1) % 7),
        ),
        (
            "deterministic contradicts",
            lambda d: d.__setitem__("deterministic", not d["deterministic"]),
        ),
    ]:
        doc = json.loads(json.dumps(valid))
        edit(doc)
        variants.append((label, doc))
    for label, doc in variants:
        target = copy_run(run, h.folder("policy-repro"))
        path = sorted(target.glob("session_*"))[-1] / "policy.json"
        path.write_text(json.dumps(doc))
        h.cli(
            c,
            ["run", "--out", str(target), "--sessions", str(REF_SESSIONS), *TINY],
            "policy.json",
            protect=[target],
            what=f"{label} (resume)",
        )
        h.reader(c, lambda path=path: Policy.load(path), "policy.json", what=label)

    def via_cli(folder, path):
        if h.rng.random() < 0.25:  # a tampered run directory, resumed
            target = copy_run(run, folder)
            shutil.copy(path, sorted(target.glob("session_*"))[-1] / "policy.json")
            return ["run", "--out", str(target), "--sessions", str(REF_SESSIONS), *TINY], [target]
        return None, []

    optional = (
        "deterministic",
        "state_index",
        "terminal",
        "tokens_placed",
        "exercise_state",
        "attempt",
        "previous_outcome",
        "paper_state",
    )
    json_reader(h, c, valid, "policy.json", via_cli, Policy.load, n, optional)


def run_configs(h: Harness, n: int, run: Path, log: Path) -> None:
    from caresser_gym.studies.rundir import RUN_DIRECTORY, read_run_config

    c = "run config JSON"
    valid = json.loads((run / "config.json").read_text())
    target = copy_run(run, h.folder("config-deep"))
    (target / "config.json").write_text("[" * 100_000 + "]" * 100_000)
    h.cli(
        c,
        ["run", "--out", str(target), "--sessions", str(REF_SESSIONS), *TINY],
        "config.json",
        protect=[target],
        what="deep nesting (resume)",
    )

    def via_cli(folder, path):
        target = copy_run(run, folder)
        shutil.copy(path, target / "config.json")
        if h.rng.random() < 0.5:
            return ["update", str(target), str(log)], [target]
        return ["run", "--out", str(target), "--sessions", str(REF_SESSIONS), *TINY], [target]

    optional = schema_optional(RUN_DIRECTORY.schema)
    for _ in range(n):
        text, how = bad_json(valid, h.rng, optional=optional)
        f = h.folder("config")
        path = f / "config.json"
        path.write_text(text)
        argv, protect = via_cli(f, path)
        h.cli(c, argv, str(f), protect=protect, what=f"{how} via CLI")
        h.reader(c, lambda f=f: read_run_config(f), "config.json", what=f"{how} via reader")


def session_logs(h: Harness, n: int, offline_run: Path) -> None:
    from caresser_gym.records.logs import session_log

    c = "session-log CSV"
    # Reproducers: full-width / Arabic-Indic digits, 0_1, padding, 1e300, a timeout with an
    # elapsed time, a duplicated column, a header only.
    for i in range(n):
        text, how = bad_log(h.rng, session=7 if i % 3 == 0 else None)
        f = h.folder("log")
        path = f / "log.csv"
        path.write_bytes(text.encode("latin-1" if how == "binary" else "utf-8"))
        if i % 3 == 0:
            target = copy_run(offline_run, f)
            h.cli(
                c,
                ["update", str(target), str(path)],
                "log.csv",
                protect=[target],
                what=f"{how} via update",
            )
        else:
            out = f / "learned"
            h.cli(
                c,
                ["learn", "--episodes", str(path), "--out", str(out)],
                "log.csv",
                what=f"{how} via learn",
            )
        h.reader(c, lambda path=path: session_log(path), "log.csv", what=f"{how} via reader")


def last(run: Path) -> Path:
    return sorted(run.glob("session_*"))[-1]


def run_state(h: Harness, run: Path) -> None:
    c = "run directory state"
    tampering = [
        (
            "step out of sequence",
            lambda t: sorted(t.glob("session_*"))[-1].rename(t / "session_09_to_policy_07"),
        ),
        ("foreign step name", lambda t: (t / "session_xx_to_policy_02").mkdir()),
        (
            "step without policy",
            lambda t: (sorted(t.glob("session_*"))[-1] / "policy.json").unlink(),
        ),
        (
            "step log renumbered",
            lambda t: (sorted(t.glob("session_*"))[-1] / "log.csv").write_text(
                (sorted(t.glob("session_*"))[-1] / "log.csv").read_text().replace("\n8,", "\n9,")
            ),
        ),
        (
            "played.json broken",
            lambda t: (sorted(t.glob("session_*"))[-1] / "played.json").write_text(
                '{"session": 1e999}'
            ),
        ),
        (
            "learned.json repeated key",
            lambda t: (t / "offline_to_policy_01" / "learned.json").write_text(
                '{"policy": 1, "policy": 1}'
            ),
        ),
        ("patient copy removed", lambda t: shutil.rmtree(t / "patient")),
        (
            "temporaries and a foreign file",
            lambda t: (
                (t / "notes.txt").write_text("mine"),
                (t / ".summary.csv.abcdefgh.tmp").write_text(""),
                (t / "session_08_to_policy_03" / "policy.json").write_text("{}"),
            ),
        ),
        (
            "profile.json a directory",
            lambda t: (
                (sorted(t.glob("session_*"))[-1] / "profile.json").unlink(),
                (sorted(t.glob("session_*"))[-1] / "profile.json").mkdir(),
            ),
        ),
        (
            "profile.json unknown key",
            lambda t: (sorted(t.glob("session_*"))[-1] / "profile.json").write_text(
                '{"name": "x", "age": 80}'
            ),
        ),
        ("old layout", lambda t: (t / "config.json").write_text('{"format": "caresser-run/1"}')),
        (
            "patient.bif cut",
            lambda t: (last(t) / "patient.bif").write_text(
                (last(t) / "patient.bif").read_text()[:300]
            ),
        ),
        (
            "therapist.bif a directory",
            lambda t: ((last(t) / "therapist.bif").unlink(), (last(t) / "therapist.bif").mkdir()),
        ),
        (
            "step log a directory",
            lambda t: ((last(t) / "log.csv").unlink(), (last(t) / "log.csv").mkdir()),
        ),
    ]
    for label, tamper in tampering:
        target = copy_run(run, h.folder("state"))
        tamper(target)
        argv = ["run", "--out", str(target), "--sessions", str(REF_SESSIONS), *TINY]
        h.cli(c, argv, str(target), protect=[target], what=label)


def patient_folders(h: Harness) -> None:
    c = "patient folder"
    source = default_patient_dir()
    log1 = "therapist_session_1.csv"
    tampering = [
        (
            "truth/virtual.json drift as text",
            "truth/virtual.json",
            lambda t: t.write_text(t.read_text().replace('"drift": 0.05', '"drift": "0.05"')),
        ),
        (
            "truth/virtual.json unknown key",
            "virtual.json",
            lambda t: t.write_text('{"name": "x", "extra": 1}'),
        ),
        ("truth/ removed", "truth", lambda t: shutil.rmtree(t)),
        (
            "therapist logs removed",
            "therapist_session_*.csv",
            lambda t: [p.unlink() for p in t.parent.glob("therapist_session_*.csv")],
        ),
        (
            "a therapist log out of its bin",
            log1,
            lambda t: t.write_text(
                t.read_text().replace(",correct_slow,11.228,", ",correct_slow,1.228,")
            ),
        ),
        (
            "a therapist log with Arabic-Indic digits",
            log1,
            lambda t: t.write_text(t.read_text().replace("\n1,1,", "\n\u0661,1,", 1)),
        ),
        ("questionnaire removed", "questionnaire.json", lambda t: t.unlink()),
        ("questionnaire a directory", "questionnaire.json", lambda t: (t.unlink(), t.mkdir())),
    ]
    for label, names, tamper in tampering:
        folder = h.folder("patient")
        patient = Path(shutil.copytree(source, folder / "patient"))
        target = patient / names if "*" not in names else patient / log1
        if names == "virtual.json":
            target = patient / "truth" / "virtual.json"
        tamper(target)
        argv = ["run", "--patient", str(patient), "--out", str(folder / "run"), *TINY]
        h.cli(c, argv, str(folder), protect=[patient], what=label)


def irl_boundary(h: Harness) -> None:
    """The public functions of ``irl`` on non-finite, unnormalised or empty inputs (issue 10,
    items 2 and 3): each must raise a one-line ValueError naming the argument."""
    import warnings

    import numpy as np

    import irl

    c = "irl boundary (Python API)"
    rng = np.random.default_rng(0)
    n_s, n_a, horizon = 5, 3, 4
    # float32 throughout: the harness runs with jax's default precision (x64 off)
    transition = rng.dirichlet(np.ones(n_s), size=(n_s, n_a)).astype(np.float32)
    initial = np.full(n_s, 1 / n_s, dtype=np.float32)
    mdp = irl.TabularMDP(transition, initial, horizon=horizon)
    discounted = irl.TabularMDP(transition, initial, discount=0.9)
    features = rng.random((n_s, n_a, 2), dtype=np.float32)
    uniform = np.full((n_s, n_a), 1 / n_a, dtype=np.float32)
    demos = irl.Demonstrations(
        rng.integers(0, n_s, (3, horizon)), rng.integers(0, n_a, (3, horizon))
    )

    def with_entry(array, value, index=(1, 1)):
        out = np.array(array, dtype=np.float32)
        out[index] = value
        return out

    cases = []
    for value in (np.nan, np.inf, -np.inf, 3e38):
        reward = with_entry(np.zeros((n_s, n_a)), value)
        for name, planner in [
            ("soft_value_iteration", irl.soft_value_iteration),
            ("value_iteration", irl.value_iteration),
            ("log_partition", irl.log_partition),
        ]:
            for m, label in ((mdp, "finite"), (discounted, "discounted")):
                cases.append(
                    (f"{name}({label}) reward[1, 1] = {value}", "reward", planner, (m, reward))
                )
    for label, policy in [
        ("rows summing to 5", uniform * 5),
        ("a NaN", with_entry(uniform, np.nan)),
        ("an inf", with_entry(uniform, np.inf)),
        ("a negative entry", with_entry(uniform, -0.5, (0, 0))),
    ]:
        for m, kind in ((mdp, "finite"), (discounted, "discounted")):
            cases.append(
                (
                    f"occupancy_measures({kind}) policy with {label}",
                    "policy",
                    irl.occupancy_measures,
                    (m, policy),
                )
            )
    for label, bad in [
        ("a NaN", with_entry(transition, np.nan, (1, 0, 0))),
        ("rows summing to 2", transition * 2),
        ("a negative entry", with_entry(transition, -0.1, (0, 0, 0))),
    ]:
        cases.append(
            (f"TabularMDP transition with {label}", "transition", irl.TabularMDP, (bad, initial, 4))
        )
    cases.append(
        (
            "TabularMDP initial summing to 1.4",
            "initial",
            irl.TabularMDP,
            (transition, np.full(n_s, 1.4 / n_s), 4),
        )
    )
    cases.append(
        (
            "TabularMDP initial with a NaN",
            "initial",
            irl.TabularMDP,
            (transition, with_entry(initial, np.nan, 0), 4),
        )
    )
    empty = irl.Demonstrations(np.zeros((0, horizon), int), np.zeros((0, horizon), int))
    padding = irl.Demonstrations(
        np.zeros((3, horizon), int), np.zeros((3, horizon), int), lengths=[0, 0, 0]
    )
    out_of_range = irl.Demonstrations(np.full((2, horizon), n_s), np.zeros((2, horizon), int))
    for label, d, names in [
        ("zero demonstrations", empty, "demonstrations"),
        ("padding-only demonstrations", padding, "demonstrations"),
        ("a state out of range", out_of_range, "demonstrations"),
    ]:
        cases.append((f"mce_irl with {label}", names, irl.mce_irl, (mdp, features, d)))
    for value in (np.nan, np.inf):
        cases.append(
            (
                f"mce_irl features[1, 1, 0] = {value}",
                "features",
                irl.mce_irl,
                (mdp, with_entry(features, value, (1, 1, 0)), demos),
            )
        )
    for name, value in [("l2", -1.0), ("learning_rate", float("nan")), ("max_iterations", 0)]:
        cases.append(
            (
                f"mce_irl {name}={value}",
                name,
                lambda *a, name=name, value=value: irl.mce_irl(*a, **{name: value}),
                (mdp, features, demos),
            )
        )
    for what, names, function, args in cases:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            h.reader(c, lambda f=function, a=args: f(*a), names, what=what)


def processes(h: Harness, run_args: list[str]) -> None:
    """Ctrl-C, two runs side by side, kill -9 at random moments: in real processes."""
    env = os.environ | {"PYTHONPATH": str(ROOT)}

    def start(out: Path) -> subprocess.Popen:
        return subprocess.Popen(
            [sys.executable, "-m", "caresser_gym.cli", "run", "--out", str(out), *run_args],
            env=env,
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )

    def wait(path: Path, process: subprocess.Popen) -> None:
        while not path.exists() and process.poll() is None:
            time.sleep(0.02)

    reference = h.work / "process-reference"
    p = start(reference)
    p.communicate()
    c = "interruption (processes)"
    # Ctrl-C
    out = h.folder("sigint") / "run"
    p = start(out)
    wait(out / "offline_to_policy_01", p)
    p.send_signal(signal.SIGINT)
    _, err = p.communicate()
    outcome, detail = classify_cli(p.returncode, err, "rerun the same command to resume")
    if p.returncode != 130:
        outcome = "unclear"
    h.record(c, outcome, "Ctrl-C during run", detail)
    # two runs into one directory
    out = h.folder("dup") / "run"
    first = start(out)
    wait(out / ".lock", first)
    first.send_signal(signal.SIGSTOP)  # holding the lock, whatever the machine's speed
    second = start(out)
    _, err = second.communicate()
    first.send_signal(signal.SIGCONT)
    first.communicate()
    h.record(
        c,
        *classify_cli(second.returncode, err, f"locked by process {first.pid}"),
        "two runs, one directory",
    )
    # kill -9 at random moments, then resume
    out = h.folder("kill") / "run"
    for trial in range(2 if h.quick else 8):
        p = start(out)
        if trial % 2:
            deadline = time.monotonic() + h.rng.uniform(0.5, 30)
            while time.monotonic() < deadline and p.poll() is None:
                time.sleep(0.02)
        else:
            while p.poll() is None and not (
                out.is_dir() and any(x.name.endswith(".tmp") for x in out.rglob("*"))
            ):
                time.sleep(0.005)
        p.kill()
        p.communicate()
        rerun = start(out)
        _, err = rerun.communicate()
        same = _same(out, reference)
        left = [x for x in out.rglob("*") if x.name.endswith(".tmp")]
        if rerun.returncode != 0:
            h.record(c, "unclear", f"kill -9 #{trial}, resume", err[-300:])
        elif not same or left:
            h.record(
                c,
                "data lost",
                f"kill -9 #{trial}, resume",
                f"differs: {not same}, temporaries: {left}",
            )
        else:
            h.record(c, "clear error", f"kill -9 #{trial}, resume")
        shutil.rmtree(out)


# --- issue 23: sweep specs, sweep / study / benchmark folders, integer options, the env ------

SELFTEST_SPEC = 'kind = "selftest"\nseeds = [0, 1, 2]\n[grid]\nx = [1.0, 2.0]\n'
"""A valid spec of 6 cells (results.csv: cell_id,job,seed,x,status,value,draw,digest)."""
_XS = ", ".join(f"{i}.0" for i in range(100))
_YS = ", ".join(map(str, range(100)))
BAD_SPECS = [
    ('kind = "selftest"\nreplications = 9223372036854775807\n', "replications"),
    ('kind = "selftest"\nreplications = 0\n', "replications"),
    (
        f'kind = "selftest"\nreplications = 1000\n[grid]\nx = [{_XS}]\ny = [{_YS}]\n',
        "cells",
    ),
    ('kind = "selftest"\n[grid]\nx = [nan, nan]\n', "grid.x[0]"),
    ('kind = "selftest"\n[params]\nx = inf\n', "params.x"),
    ('kind = "study-replication"\n[params]\nmci = 9223372036854775807\n', "mci"),
    ('kind = "study-replication"\n[params]\nsessions = 9223372036854775807\n', "sessions"),
    (
        'kind = "benchmark-cell"\n[params]\nmethod = "q_learning"\nbudget = 9223372036854775807\n',
        "budget",
    ),
    ('kind = ".x:Y"\n', "kind"),
    ('kind = "os:path"\n', "kind"),
    ('kind = "caresser_gym.nope:X"\n', "kind"),
    ('kind = "study-replication"\n[params]\ntables = "../../escape"\n', "params.tables"),
    ('kind = "study-replication"\n[params]\ntables = "a/../../b"\n', "params.tables"),
    ('kind = "selftest"\n[grid]\nx = [1.0, 1]\n', "grid.x"),
    ('kind = "selftest"\nseeds = [0, 0]\n', "seeds"),
    ('kind = "selftest"\nseeds = [-1]\n', "seeds[0]"),
    ('kind = "selftest"\n[grid]\nz = [1]\n', "grid.z"),
    ('kind = "selftest"\nidentity = "x"\n', "identity"),
    ('kind = "selftest"\n[grid]\nx = 1.0\n', "grid.x"),
    ("kind = \n", "not valid TOML"),
]
SPEC_VALUES = [True, -1, 2**63 - 1, 1.5, "x", float("nan"), float("inf"), [], [1, 1], {}]


def _toml(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float) and value != value:
        return "nan"
    if isinstance(value, float) and value in (float("inf"), float("-inf")):
        return "inf" if value > 0 else "-inf"
    if isinstance(value, dict):
        return "{}"
    return json.dumps(value)


def sweep_specs(h: Harness, n: int) -> None:
    """Specs invalid by construction: each a one-line error naming the spec file and field."""
    c = "sweep specs"
    f = h.folder("specs")
    cases = list(BAD_SPECS)
    # Generated: a selftest parameter, a benchmark or study parameter, or the seeds given a
    # value of the wrong kind, out of range or repeated.
    wrong = {
        "x": [True, "x", float("nan"), float("inf"), [1.0, 1.0]],
        "y": [True, 1.5, "1", [1, 1]],
        "sleep": [-1.0, float("nan"), "0"],
        "work": [-1, 1.5, True],
        "replications": [0, -1, 2**63 - 1, 1.5, True, "3"],
        "seeds": [[], [-1], [0, 0], [1.5], ["0"], 3, [True]],
    }
    for _ in range(n):
        name = h.rng.choice(sorted(wrong))
        value = h.rng.choice(wrong[name])
        if name in ("replications", "seeds"):
            text = f'kind = "selftest"\n{name} = {_toml(value)}\n'
        elif isinstance(value, list):
            text = f'kind = "selftest"\n[grid]\n{name} = {_toml(value)}\n'
        else:
            text = f'kind = "selftest"\n[params]\n{name} = {_toml(value)}\n'
        cases.append((text, name))
    for i, (text, names) in enumerate(cases):
        spec = f / f"spec-{i}.toml"
        spec.write_text(text)
        out = f / f"out-{i}"
        h.cli(c, ["sweep", str(spec), "--out", str(out), "--quiet"], names, what=text[:120])
    latin = f / "latin.toml"
    latin.write_bytes('kind = "selftest"\ndescription = "caf\xe9"\n'.encode("latin-1"))
    h.cli(c, ["sweep", str(latin), "--out", str(f / "latin")], str(latin), what="latin-1 spec")


def _results_edits(h: Harness, lines: list[str], n: int) -> list[tuple[str, str]]:
    """(text, how) of results.csv files edited as a careless or hostile hand would."""

    def at(i: int, text: str) -> str:
        return "".join([*lines[:i], text, *lines[i + 1 :]])

    edits = [
        (at(1, lines[1].replace(",ok,", ",ok,9")), "a changed value"),
        (at(2, lines[2].replace(",1,", ",7,", 1)), "a changed seed"),
        (at(1, lines[1].replace(",1.0,", ",3.0,")), "a changed setting"),
        ("".join([*lines, lines[1]]), "a duplicate cell_id"),
        (at(5, " " + lines[5]), "the id ' 4'"),
        (at(5, "+" + lines[5]), "the id '+4'"),
        (at(5, "\u0664" + lines[5][1:]), "a non-ASCII digit"),
        (at(2, "1_0" + lines[2][1:]), "the id '1_0'"),
        ("".join(lines)[:-20], "a truncated last row"),
        (at(6, lines[6][: lines[6].index(",ok") + 3] + ",,,\n"), "status ok with no values"),
        (at(0, lines[0].replace("status", "state")), "a renamed column"),
        (at(0, lines[0].replace("value", "valu")), "a renamed value column"),
        (at(3, '2,selftest,"2,1.0,ok,1\n'), "an unclosed quote"),
        (at(3, lines[3].replace("ok", "o\0k")), "a NUL byte"),
        (at(2, lines[2].rstrip("\n") + ",extra\n"), "an extra field"),
        ("".join([*lines, "9,selftest,0,1.0,ok,1,0.5,hx\n"]), "a row of another sweep"),
    ]
    junk = [" 4", "+4", "\u0664", "1_0", "", "x", '"', "\0", "nan", "1e999", "-1", "ok", "error"]
    for _ in range(n):
        i = h.rng.randrange(1, len(lines))
        fields = lines[i].rstrip("\n").split(",")
        j = h.rng.randrange(len(fields))
        value = h.rng.choice([v for v in junk if v != fields[j]])
        fields[j] = value
        edits.append((at(i, ",".join(fields) + "\n"), f"line {i + 1} field {j} = {value!r}"))
    return edits


def sweep_folders(h: Harness, n: int) -> None:
    """A finished sweep whose results.csv or marker was edited: refused, naming the file (and
    line), nothing rewritten."""
    c = "sweep folders"
    f = h.folder("sweeps")
    spec = f / "spec.toml"
    spec.write_text(SELFTEST_SPEC)
    ref = f / "ref"
    with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(io.StringIO()):
        assert main(["sweep", str(spec), "--out", str(ref), "--workers", "1", "--quiet"]) == 0
    lines = (ref / "results.csv").read_text().splitlines(keepends=True)
    for i, (text, how) in enumerate(_results_edits(h, lines, n)):
        target = f / f"case-{i}"
        shutil.copytree(ref, target)
        (target / "results.csv").write_text(text, encoding="utf-8")
        argv = ["sweep", str(spec), "--out", str(target), "--quiet"]
        h.cli(c, argv, "results.csv", protect=[target], what=f"results.csv: {how}")
    empty = f / "cwd"
    empty.mkdir()
    h.cli(c, ["sweep", str(spec), "--out", "", "--quiet"], "--out", protect=[empty], cwd=empty)
    marker = json.loads((ref / "sweep.json").read_text())
    for how, edited in [
        ("identity 'x'", marker | {"identity": "x"}),
        ("identity of a list", marker | {"identity": {"blocks": [1]}}),
        ("another format", marker | {"format": "caresser-sweep/9"}),
        ("not an object", [marker]),
    ]:
        target = f / f"marker-{how.replace(' ', '-')}"
        shutil.copytree(ref, target)
        (target / "sweep.json").write_text(json.dumps(edited))
        argv = ["sweep", str(spec), "--out", str(target), "--quiet"]
        for fresh in ([], ["--fresh"]):
            h.cli(c, [*argv, *fresh], "--", protect=[target], what=f"sweep.json: {how} {fresh}")


def _user_folder(root: Path, name: str, entries: dict[str, str | None]) -> Path:
    """A folder holding a user's files (None: an empty folder)."""
    folder = root / name
    folder.mkdir()
    for entry, text in entries.items():
        if text is None:
            (folder / entry).mkdir()
        else:
            (folder / entry).write_text(text)
    return folder


STUDY = ["--replications", "2", "--quick", "--variants", "frozen", "--quiet", "--no-plots"]
BENCHMARK = ["--quick", "--quiet", "--workers", "1"]


def study_folders(h: Harness) -> None:
    """A user's files where caresser study (or persona-study) is pointed: refused, nothing
    overwritten or deleted (also with --fresh); --out '' refused; a malformed study.json for
    --table."""
    c = "study folders"
    f = h.folder("studies")
    cases = [
        ({"sessions.csv": "mine"}, "--out"),
        ({"study.json": "{}"}, "--out"),
        ({"therapist.csv": "mine", "figures": None}, "--out"),
        ({"replications": None, "notes.txt": "mine"}, "--out"),
        ({"sweep": None, "policies.npz": "mine"}, "--out"),
        ({"study-folder.json": "mine", "sessions.csv": "mine"}, "--out"),
        ({"study-folder.json": "{}", "sessions.csv": "mine"}, "--out"),
        ({"study-folder.json": '{"format": "caresser-study/1", "x": 1}'}, "study-folder.json"),
        ({"study-folder.json": '{"format": "caresser-study/1"}', "sweep": None}, "--out"),
    ]
    for i, (entries, names) in enumerate(cases):
        if "sweep" in entries:  # a sweep folder that is not a sweep's
            folder = _user_folder(f, f"case-{i}", entries)
            (folder / "sweep" / "results.csv").write_text("mine")
            names = names if "study-folder.json" not in entries else "sweep"
        else:
            folder = _user_folder(f, f"case-{i}", entries)
        for fresh in ([], ["--fresh"]):
            argv = ["study", "--out", str(folder), *STUDY, *fresh]
            h.cli(c, argv, names, protect=[folder], what=f"{sorted(entries)} {fresh}")
    empty = f / "cwd"
    empty.mkdir()
    h.cli(c, ["study", "--out", "", *STUDY], "--out", protect=[empty], cwd=empty)
    valid = json.loads((ROOT / "docs" / "study" / "study.json").read_text())
    for i, document in enumerate(
        [
            {},
            [],
            {k: v for k, v in valid.items() if k != "patients"},
            valid | {"variants": {name: 1 for name in valid["variants"]}},
            valid | {"replications": "20"},
            valid | {"measures": {"robot_sd": {"mean": "x"}}},
            valid | {"world": None},
        ]
    ):
        folder = _user_folder(f, f"table-{i}", {"study.json": json.dumps(document)})
        h.cli(c, ["study", "--out", str(folder), "--table"], "study.json", protect=[folder])
    persona_cases = [
        ({"rows.csv": "mine", "table.md": "mine"}, "--out"),
        ({"notes.txt": "mine"}, "--out"),
        ({"persona-study.json": "mine", "rows.csv": "mine"}, "--out"),
        ({"persona-study.json": '{"format": "caresser-persona-study/1", "x": 1}'}, "persona-study"),
        ({"persona-study.json": '{"format": "caresser-study/1"}', "table.md": "mine"}, "--out"),
    ]
    for i, (entries, names) in enumerate(persona_cases):
        folder = _user_folder(f, f"persona-{i}", entries)
        argv = ["persona-study", "--out", str(folder), "--replications", "1", "--quiet"]
        h.cli(c, argv, names, protect=[folder], what=f"persona-study {sorted(entries)}")


def benchmark_folders(h: Harness) -> None:
    """A stray benchmark.json or a user's files where caresser benchmark is pointed: refused,
    nothing overwritten or deleted (also with --fresh); --out '' refused."""
    c = "benchmark folders"
    f = h.folder("benchmarks")
    markers = [
        "mine",
        "{}",
        "[]",
        '{"format": "caresser-benchmark/1"}',
        '{"format": "caresser-benchmark/1", "grid": 3, "spec": "sweep/spec.toml"}',
        '{"format": "caresser-benchmark/1", "grid": "g", "spec": "x", "extra": 1}',
        '{"format": "caresser-benchmark/2", "grid": "g", "spec": "sweep/spec.toml"}',
    ]
    for i, marker in enumerate(markers):
        entries = {"benchmark.json": marker, "results.csv": "mine", "plots": None}
        folder = _user_folder(f, f"case-{i}", entries)
        (folder / "plots" / "figure.png").write_text("mine")
        names = "benchmark" if "caresser-benchmark/1" not in marker else "benchmark.json"
        for fresh in ([], ["--fresh"]):
            argv = ["benchmark", "--out", str(folder), *BENCHMARK, *fresh]
            h.cli(c, argv, names, protect=[folder], what=f"benchmark.json {marker!r} {fresh}")
    marked = {
        "benchmark.json": json.dumps(
            {"format": "caresser-benchmark/1", "grid": "g", "spec": "sweep/spec.toml"}
        ),
        "sweep": None,
    }
    folder = _user_folder(f, "marked", marked)
    (folder / "sweep" / "results.csv").write_text("mine")
    for fresh in ([], ["--fresh"]):
        argv = ["benchmark", "--out", str(folder), *BENCHMARK, *fresh]
        h.cli(c, argv, "sweep", protect=[folder], what=f"a user's sweep/ {fresh}")
    folder = _user_folder(f, "user", {"summary.md": "mine", "sweep": None})
    for fresh in ([], ["--fresh"]):
        argv = ["benchmark", "--out", str(folder), *BENCHMARK, *fresh]
        h.cli(c, argv, "--out", protect=[folder], what=f"a user's summary.md {fresh}")
    empty = f / "cwd"
    empty.mkdir()
    h.cli(c, ["benchmark", "--out", "", *BENCHMARK], "--out", protect=[empty], cwd=empty)


def integer_options(h: Harness) -> None:
    """Every integer option of every command: over its bound, beyond int64, written with an
    underscore, a sign or another script's digits."""
    from caresser_gym.cli import INTEGER_BOUNDS, _AtMost, build_parser

    c = "integer options (CLI)"
    f = h.folder("integers")
    parser = build_parser()
    commands = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    texts = ["99999999999999999999", "1_000", "\u0663", "\uff13", "+3", " 3", "3.0", "1e3"]
    required = {"benchmark": ["--out", str(f / "b")], "learn": ["--episodes", str(f / "e.csv")]}
    for name, sub in commands.choices.items():
        for action in sub._actions:
            if not isinstance(action.type, _AtMost) and action.type not in (int,):
                continue
            flag = action.option_strings[-1]
            values = [
                str(INTEGER_BOUNDS.get(flag, 0) + 1),
                *h.rng.sample(texts, 3 if h.quick else len(texts)),
            ]
            for value in values:
                argv = [name, *required.get(name, []), f"{flag}={value}"]
                if name in ("update",):
                    continue
                h.cli(c, argv, flag)


def env_arguments(h: Harness) -> None:
    """The env's and the vector env's arguments of the wrong kind or out of range."""
    import numpy as np

    from caresser_gym.envs.caresser import CaresserEnv
    from caresser_gym.envs.vector import CaresserVectorEnv

    c = "env arguments (Python API)"
    cases = [
        (lambda: CaresserEnv(patient=123), "patient", "patient=123"),
        (lambda: CaresserEnv(patient=[1]), "patient", "patient=[1]"),
        (lambda: CaresserEnv(patient=b"default"), "patient", "patient=b'default'"),
        (lambda: CaresserEnv(patient="random", patient_seed=1.5), "patient_seed", "seed 1.5"),
        (lambda: CaresserEnv(patient="random", patient_seed="1"), "patient_seed", "seed '1'"),
        (lambda: CaresserEnv(patient="random", patient_seed=-1), "patient_seed", "seed -1"),
        (lambda: CaresserEnv(patient="random", patient_seed=True), "patient_seed", "seed True"),
        (lambda: CaresserEnv(patient="random", patient_seed=0, n_levels=10**6), "n_levels", "L"),
        (lambda: CaresserEnv(patient="random", patient_seed=0, n_levels=1.5), "n_levels", "L"),
        (lambda: CaresserEnv(patient="random", patient_seed=0, max_attempts=10**6), "max_att", "K"),
        (lambda: CaresserEnv(timeout="15"), "timeout", "timeout '15'"),
        (lambda: CaresserEnv(render_mode="rgb"), "render_mode", "render_mode 'rgb'"),
        (lambda: CaresserEnv().reset(seed=1.5), "seed", "reset(seed=1.5)"),
        (lambda: CaresserEnv().reset(seed="1"), "seed", "reset(seed='1')"),
        (lambda: CaresserEnv().reset(seed=-1), "seed", "reset(seed=-1)"),
        (lambda: CaresserVectorEnv(10**9), "num_envs", "num_envs=10**9"),
        (lambda: CaresserVectorEnv(0), "num_envs", "num_envs=0"),
        (lambda: CaresserVectorEnv(2.0), "num_envs", "num_envs=2.0"),
        (lambda: CaresserVectorEnv(2, max_episode_steps="3"), "max_episode_steps", "'3'"),
        (lambda: CaresserVectorEnv(2, max_episode_steps=1.5), "max_episode_steps", "1.5"),
        (lambda: CaresserVectorEnv(2, max_episode_steps=0), "max_episode_steps", "0"),
        (lambda: CaresserVectorEnv(2, patient=123), "patient", "vector patient=123"),
        (lambda: CaresserVectorEnv(3).reset(seed=1.5), "seed", "vector reset(seed=1.5)"),
        (lambda: CaresserVectorEnv(3).reset(seed="1"), "seed", "vector reset(seed='1')"),
        (lambda: CaresserVectorEnv(3).reset(seed=[1.5, 2.5, 3.5]), "seed[0]", "[1.5, ...]"),
        (lambda: CaresserVectorEnv(3).reset(seed=["1", "2", "3"]), "seed[0]", "['1', ...]"),
        (lambda: CaresserVectorEnv(3).reset(seed=[1, 2]), "seed", "two seeds"),
        (lambda: CaresserVectorEnv(3).reset(seed=[0, -1, 2]), "seed[1]", "[0, -1, 2]"),
    ]

    def step(action):
        env = CaresserEnv()
        env.reset(seed=0)
        env.step(action)

    def vector_step(actions):
        envs = CaresserVectorEnv(2)
        envs.reset(seed=0)
        envs.step(actions)

    for action in [True, False, np.bool_(True), 1.5, "1", -1, 7, None, [1]]:
        cases.append((lambda a=action: step(a), "action", f"step({action!r})"))
    for actions in [np.array([True, False]), np.array([1.5, 2.0]), np.array([0, 7]), [0]]:
        cases.append((lambda a=actions: vector_step(a), "actions", f"vector step({actions!r})"))
    for call, names, what in cases:
        h.api(c, call, names, what=what)


def _same(a: Path, b: Path) -> bool:
    def files(root: Path) -> dict[str, bytes]:
        return {
            str(p.relative_to(root)): p.read_bytes()
            for p in sorted(root.rglob("*"))
            if p.is_file() and p.name != ".lock"
        }

    return files(a) == files(b)


def run_all(work: Path, *, seed: int, quick: bool) -> Harness:
    h = Harness(work, random.Random(seed), quick)
    n = 12 if quick else 40
    run = small_run(h, sessions=REF_SESSIONS)
    offline = work / "offline-run"
    with contextlib.redirect_stdout(io.StringIO()):
        assert main(["run", "--out", str(offline), "--sessions", "0", *TINY]) == 0
    log = run / "session_07_to_policy_02" / "log.csv"
    destructive(h, run)
    output_paths(h)
    settings(h)
    questionnaires(h, n)
    profiles(h, n, run)
    policies(h, n, run)
    run_configs(h, n, run, log)
    session_logs(h, n, offline)
    run_state(h, run)
    patient_folders(h)
    irl_boundary(h)
    sweep_specs(h, n)
    sweep_folders(h, n)
    study_folders(h)
    benchmark_folders(h)
    integer_options(h)
    env_arguments(h)
    if not quick:
        processes(h, ["--sessions", "2", "--seed", "5", *TINY])
    return h


def cli_main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--quick", action="store_true", help="fewer inputs, no subprocesses")
    parser.add_argument(
        "--seed", type=int, default=0, help="seed of the generated inputs (default 0)"
    )
    parser.add_argument("--out", default=None, help="also write the table to this file")
    args = parser.parse_args(argv)
    start = time.perf_counter()
    with tempfile.TemporaryDirectory(prefix="caresser-hostile-") as work:
        h = run_all(Path(work), seed=args.seed, quick=args.quick)
    table = h.table()
    table += f"\n{sum(t.tried for t in h.tallies.values())} inputs in {time.perf_counter() - start:.0f} s (seed {args.seed}{', quick' if args.quick else ''})\n"
    print(table)
    if args.out:
        Path(args.out).write_text(table)
    return 1 if h.failed() else 0


if __name__ == "__main__":
    sys.exit(cli_main())
