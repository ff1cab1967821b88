"""Tests of ``caresser sweep``'s command line and of the example specs."""

from __future__ import annotations

from pathlib import Path

import pytest

from caresser_gym.cli import main
from caresser_gym.sweep import load_spec

EXAMPLES = Path(__file__).resolve().parents[3] / "examples" / "sweeps"


def test_help_shows_every_option_with_its_default(capsys):
    with pytest.raises(SystemExit) as exit_info:
        main(["sweep", "--help"])
    assert exit_info.value.code == 0
    text = " ".join(capsys.readouterr().out.split())
    for option in ("--out", "--engine", "--workers", "--address", "--fresh", "--quiet", "--kinds"):
        assert option in text
    assert "(default local)" in text and "default runs/sweeps/<SPEC name>" in text


def test_kinds_lists_every_kind_with_its_parameters_and_defaults(capsys):
    assert main(["sweep", "--kinds"]) == 0
    text = capsys.readouterr().out
    assert "study-replication:" in text and "benchmark-cell:" in text and "selftest:" in text
    assert "    epsilon (float) = 0.3" in text
    assert "    method (str) (required)" in text


def test_a_bad_spec_is_a_one_line_error_and_exit_code_2(tmp_path, write_spec, capsys):
    spec = write_spec('kind = "selftest"\n[grid]\nx = ["high"]\n')
    assert main(["sweep", str(spec), "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err.splitlines()
    assert err == [f"caresser sweep: error: {spec}: grid.x[0] must be float, got 'high' (str)"]
    assert not (tmp_path / "out").exists()


def test_no_spec_is_an_error_that_mentions_kinds(capsys):
    assert main(["sweep"]) == 2
    assert "name a SPEC file (or --kinds" in capsys.readouterr().err


def test_a_finished_sweep_prints_its_summary_and_where_the_files_are(tmp_path, write_spec, capsys):
    spec = write_spec('kind = "selftest"\nreplications = 3\n[grid]\nx = [1.0, 2.0]\n')
    out = tmp_path / "out"
    assert main(["sweep", str(spec), "--out", str(out), "--workers", "1", "--quiet"]) == 0
    printed = capsys.readouterr()
    assert f"-> {out}: 6 cells (6 run now, 0 done before, 0 failed)" in printed.out
    assert "metric" in printed.out and "ci_low" in printed.out
    assert f"results: {out}/results.csv" in printed.out
    assert printed.err == ""  # --quiet: no progress bar
    assert (out / "summary.md").read_text().startswith("# Sweep summary: selftest")


def test_the_example_specs_are_valid_and_sized_as_documented():
    smoke = load_spec(EXAMPLES / "smoke.toml")
    assert set(smoke.kinds) == {"study-replication", "benchmark-cell"}
    study = load_spec(EXAMPLES / "study.toml")
    assert study.kinds == ("study-replication",)
    assert all(len(block.seeds) >= 20 for block in study.blocks)
    for name in ("benchmark.toml", "benchmark-full.toml"):
        benchmark = load_spec(EXAMPLES / name)
        assert benchmark.kinds == ("benchmark-cell",)
        assert all(len(block.seeds) >= 10 for block in benchmark.blocks)
        pairs = {(cell.params["method"], cell.params["regime"]) for cell in benchmark.cells()}
        assert {
            ("mce_irl", "exact-model"),
            ("mce_irl", "demo-model"),
            ("mce_irl", "explored-model"),
            ("bc", "demonstrations"),
            *((m, "env-steps") for m in ("ppo", "a2c", "dqn", "q_learning")),
            *((m, "reference") for m in ("optimal", "expert", "random")),
        } <= pairs
