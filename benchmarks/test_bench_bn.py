"""Reading a Bayesian network from a BIF file: what every resumed run and every patient the app
opens pays per network.

Two benchmarks on the bundled default patient's true patient network:

* ``pgmpy_bif_reader``: pgmpy's own ``BIFReader(path).get_model()``, the reference, measured
  first;
* ``load_patient_bif``: :func:`caresser_gym.bn.network.load_patient_bif`, which parses with
  pgmpy's reader but builds its grammars once per process and checks the network against the
  patient model; its ``extra_info`` has the ratio to the reference (``speedup_vs_pgmpy``).

Run with ``python -m pytest benchmarks/test_bench_bn.py --benchmark-only``.
Target: at least 5x faster than pgmpy's reader on the project's two-core CPU machine.
"""

from __future__ import annotations

import warnings

import pytest

from caresser_gym.bn.network import load_patient_bif
from caresser_gym.patients.profile import default_patient_dir

TARGET_SPEEDUP = 5.0
PATH = default_patient_dir() / "truth" / "patient.bif"
_RESULTS: dict[str, float] = {}


def _pgmpy_read():
    from pgmpy.readwrite import BIFReader

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return BIFReader(str(PATH)).get_model()


@pytest.mark.benchmark(group="bif")
def test_pgmpy_bif_reader(benchmark):
    network = benchmark(_pgmpy_read)
    assert network.get_cpds("PA") is not None
    if benchmark.stats is not None:
        _RESULTS["pgmpy"] = benchmark.stats.stats.mean


@pytest.mark.benchmark(group="bif")
def test_load_patient_bif(benchmark):
    load_patient_bif(PATH)  # the grammars, once per process
    model = benchmark(load_patient_bif, PATH)
    assert model.n_levels == 7
    if benchmark.stats is not None and "pgmpy" in _RESULTS:
        speedup = _RESULTS["pgmpy"] / benchmark.stats.stats.mean
        benchmark.extra_info["speedup_vs_pgmpy"] = round(speedup, 1)
        benchmark.extra_info["target_speedup"] = TARGET_SPEEDUP
