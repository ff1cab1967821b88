"""Tests of caresser_gym.records.folders: a directory is the project's only with its marker;
fresh deletes only what the project wrote; checks come before any write; the lock is held."""

from __future__ import annotations

import json

import pytest

from caresser_gym.records.folders import FolderKind, check_folder, claim
from caresser_gym.records.lock import LockHeld, acquire

KIND = FolderKind(
    what="test directory",
    marker="marker.json",
    format="test/2",
    schema="profile",  # any shipped schema that {"format": ...} fails is not used here
    owned=("marker.json", "data", "step_*"),
    older={"test/1": ("marker.json", "old_*")},
    command="caresser test",
)
META = {"format": "test/2", "seed": 1}
NAMED = FolderKind(**{**KIND.__dict__, "schema": "cohort"})


def listing(folder) -> list[str]:
    return sorted(p.name for p in folder.iterdir())


@pytest.fixture
def kind(monkeypatch):
    # A marker schema that accepts META: check_schema is the shipped one's business.
    monkeypatch.setattr(
        "caresser_gym.records.folders.read_json",
        lambda path, what, schema: json.loads(path.read_text()),
    )
    return KIND


def test_a_new_directory_gets_the_marker_and_is_resumed_with_the_same_settings(tmp_path, kind):
    folder = tmp_path / "d"
    with claim(folder, kind, META) as meta:
        assert meta == META and (folder / ".lock").is_file()
        (folder / "data").write_text("x")
    assert listing(folder) == ["data", "marker.json"]
    with claim(folder, kind, META) as meta:
        assert meta == META
    with claim(folder, kind, None) as meta:
        assert meta == META


def test_other_settings_are_refused_listing_what_differs(tmp_path, kind):
    folder = tmp_path / "d"
    with claim(folder, kind, META):
        pass
    with pytest.raises(ValueError, match=r"was made with other settings \(seed: 1 -> 2\)"):
        with claim(folder, kind, {**META, "seed": 2}):
            pass
    with pytest.raises(ValueError, match="already holds a run"):
        with claim(folder, kind, META, resume=False):
            pass


def test_fresh_deletes_only_the_owned_entries(tmp_path, kind):
    folder = tmp_path / "d"
    with claim(folder, kind, META):
        (folder / "data").write_text("x")
        (folder / "step_1").mkdir()
        (folder / "notes.txt").write_text("mine")
    with claim(folder, kind, {**META, "seed": 5}, fresh=True) as meta:
        assert meta["seed"] == 5
    assert listing(folder) == ["marker.json", "notes.txt"]


def test_a_folder_without_the_marker_is_never_written_or_cleared(tmp_path, kind):
    folder = tmp_path / "thesis"
    folder.mkdir()
    (folder / "thesis.txt").write_text("keep")
    (folder / "marker.json").write_text('{"format": "someone-else/1"}')
    with pytest.raises(
        ValueError, match=r"--out '.*thesis' is not empty and is not a test directory"
    ):
        check_folder(folder, kind, fresh=False, name="--out")
    with pytest.raises(
        ValueError,
        match=r"--fresh clears only a test directory that caresser test created.*nothing was deleted",
    ):
        with claim(folder, kind, META, fresh=True, name="--out"):
            pass
    with pytest.raises(ValueError, match=r"is not a test directory of this version"):
        with claim(folder, kind, None):
            pass
    assert listing(folder) == ["marker.json", "thesis.txt"]


def test_an_older_format_is_refused_unless_fresh_which_clears_its_own_files(tmp_path, kind):
    folder = tmp_path / "old"
    folder.mkdir()
    (folder / "marker.json").write_text('{"format": "test/1"}')
    (folder / "old_1").mkdir()
    (folder / "notes.txt").write_text("mine")
    with pytest.raises(ValueError, match=r"of an older version \(format test/1\).*pass --fresh"):
        with claim(folder, kind, META):
            pass
    with claim(folder, kind, META, fresh=True):
        pass
    assert listing(folder) == ["marker.json", "notes.txt"]


def test_temporaries_of_a_killed_writer_are_removed_when_claimed(tmp_path, kind):
    folder = tmp_path / "d"
    with claim(folder, kind, META):
        pass
    (folder / ".data.abcdefgh.tmp").write_text("")
    (folder / ".step_2.abcdefgh.tmp").mkdir()
    assert check_folder(folder, kind, fresh=False, name="d") == "current"
    with claim(folder, kind, META):
        assert listing(folder) == [".lock", "marker.json"]


def test_an_empty_folder_with_only_a_stale_lock_counts_as_new(tmp_path, kind):
    (tmp_path / ".lock").write_text('{"pid": 1}')
    assert check_folder(tmp_path, kind, fresh=False, name="d") == "new"


def test_a_held_directory_is_refused_and_left_as_it_was(tmp_path, kind):
    folder = tmp_path / "d"
    with claim(folder, kind, META):
        pass
    with acquire(folder), pytest.raises(LockHeld, match="is locked by process"):
        with claim(folder, kind, META, fresh=True):
            pass
    assert listing(folder) == ["marker.json"]


def test_the_real_marker_schema_is_applied_on_resume(tmp_path):
    folder = tmp_path / "d"
    folder.mkdir()
    (folder / "marker.json").write_text('{"format": "test/2", "seed": 1}')
    with pytest.raises(
        ValueError,
        match=r"test directory marker file '.*marker\.json': format must be 'caresser-cohort/1'",
    ):
        with claim(folder, NAMED, META):
            pass
