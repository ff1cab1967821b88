"""Tests of caresser_gym.records.io: atomic writes and JSON reading."""

from __future__ import annotations

import pytest

from caresser_gym.records.io import (
    atomic_path,
    markdown_table,
    read_json,
    write_atomic,
    write_json_atomic,
    write_text_atomic,
)


def listing(folder) -> list[str]:
    return sorted(p.name for p in folder.iterdir())


def test_write_text_atomic_creates_parent_folders_and_replaces_the_old_file(tmp_path):
    path = tmp_path / "a" / "b" / "note.txt"
    assert write_text_atomic(path, "first") == path
    assert path.read_text() == "first"
    write_text_atomic(path, "second – ünïcode")
    assert path.read_text(encoding="utf-8") == "second – ünïcode"
    assert listing(path.parent) == ["note.txt"]


def test_a_failing_writer_leaves_the_old_file_intact_and_no_temp_files(tmp_path):
    path = tmp_path / "model.bif"
    path.write_text("old contents")

    def half_write_then_fail(tmp):
        tmp.write_text("new, but trunc")
        raise RuntimeError("disk full")

    with pytest.raises(RuntimeError, match="disk full"):
        write_atomic(path, half_write_then_fail)
    assert path.read_text() == "old contents"
    assert listing(tmp_path) == ["model.bif"]


def test_a_failing_first_write_creates_no_file_at_all(tmp_path):
    def fail(tmp):
        raise ValueError("invalid model")

    with pytest.raises(ValueError, match="invalid model"):
        write_atomic(tmp_path / "new.json", fail)
    assert listing(tmp_path) == []


def test_an_interrupt_during_the_write_also_cleans_up(tmp_path):
    path = tmp_path / "log.csv"
    path.write_text("old")
    with pytest.raises(KeyboardInterrupt), atomic_path(path) as tmp:
        tmp.write_text("partial")
        raise KeyboardInterrupt
    assert path.read_text() == "old"
    assert listing(tmp_path) == ["log.csv"]


def test_the_temporary_file_lives_next_to_the_destination(tmp_path):
    with atomic_path(tmp_path / "out.txt") as tmp:
        assert tmp.parent == tmp_path
        assert tmp.name.startswith(".out.txt.") and tmp.name.endswith(".tmp")
        tmp.write_text("x")
    assert listing(tmp_path) == ["out.txt"]


def test_write_json_atomic_is_indented_in_insertion_order_and_byte_stable(tmp_path):
    path = tmp_path / "q.json"
    obj = {"b": [1, 2], "a": {"y": 1.5, "x": None}}
    write_json_atomic(path, obj)
    first = path.read_bytes()
    assert first.decode() == (
        '{\n  "b": [\n    1,\n    2\n  ],\n  "a": {\n    "y": 1.5,\n    "x": null\n  }\n}\n'
    )
    write_json_atomic(path, {"b": [1, 2], "a": {"y": 1.5, "x": None}})
    assert path.read_bytes() == first
    assert read_json(path, "test") == obj


def test_read_json_names_a_missing_file(tmp_path):
    with pytest.raises(ValueError, match=r"cannot read questionnaire file '.*missing\.json'"):
        read_json(tmp_path / "missing.json", "questionnaire")


def test_read_json_names_the_file_line_and_column_of_a_syntax_error(tmp_path):
    path = tmp_path / "broken.json"
    path.write_text('{\n  "format": "caresser-questionnaire/1",\n  "patient": \n}\n')
    with pytest.raises(
        ValueError,
        match=r"questionnaire file '.*broken\.json' is not valid JSON: .* at line 4, column 1",
    ):
        read_json(path, "questionnaire")


def test_read_json_names_a_file_that_is_not_utf_8_text(tmp_path):
    path = tmp_path / "binary.json"
    path.write_bytes(b"\xff\xfe{}")
    with pytest.raises(ValueError, match=r"questionnaire file '.*binary\.json' is not UTF-8 text"):
        read_json(path, "questionnaire")


def test_markdown_table_formats_floats_and_escapes_pipes():
    import pandas as pd

    text = markdown_table(pd.DataFrame({"a": ["x|y", "z"], "b": [1.234, 5]}))
    assert text == "| a | b |\n|---|---|\n| x\\|y | 1.23 |\n| z | 5.00 |\n"
    assert markdown_table(pd.DataFrame({"n": [0.5]}), float_format="{:.3f}").endswith("| 0.500 |\n")
