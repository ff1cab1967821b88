"""Set-up for the whole suite: one JAX compilation cache for every test process.

``import caresser_gym`` turns on JAX's persistent compilation cache in the user's cache
directory (:mod:`caresser_gym._jax`); ``irl`` alone (tests/irl) turns on none. The suite must
not write in the user's cache, and should compile each program once however many processes
need it, so before anything imports JAX this points JAX at one directory for the session, with
most of XLA's optimisations off: ``tests/caresser_gym/jax_cache.py`` says how, and how to keep
the directory from one run to the next (``CARESSER_TEST_JAX_CACHE_DIR``). Without the
optimisations, the CPU time of tests/irl/test_mce_solve.py and test_occupancy.py fell from 69 s
to 46 s; the benchmarks (``pytest benchmarks --benchmark-only``) still time the optimised
programs.

Property-based tests (hypothesis) run derandomized: the same examples on every run, so that a CI
run is reproducible. ``HYPOTHESIS_PROFILE=explore`` searches with fresh random examples instead
(what to run by hand to look for new failures).
"""

from __future__ import annotations

import os
import signal

from hypothesis import settings
from jax_cache import share_compilation_cache

# A test process may start with SIGINT ignored (a pytest-xdist worker, or a run started in the
# background by a non-interactive shell), and a process started with SIGINT ignored keeps
# ignoring it: the commands that the tests interrupt would never see their Ctrl-C. Taking
# Python's handler back makes the children start with the default.
if signal.getsignal(signal.SIGINT) is signal.SIG_IGN:
    signal.signal(signal.SIGINT, signal.default_int_handler)

share_compilation_cache()

settings.register_profile("reproducible", derandomize=True, print_blob=True)
settings.register_profile("explore", derandomize=False, print_blob=True)
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "reproducible"))


def pytest_collection_modifyitems(config, items) -> None:
    """The files with the most slow tests first, each file's tests in their own order.

    pytest-xdist (``--dist loadfile``) hands the files to its workers in the order collected:
    a file of slow tests collected last (tests/irl's, after tests/caresser_gym's) would run on
    one worker at the end while the others wait. Started first, the long files run side by
    side and the many short ones fill the gaps. The order follows the ``slow`` markers, so it
    needs no list of file names to keep up to date.
    """

    def file_of(item) -> str:
        return item.nodeid.split("::")[0]

    slow_tests: dict[str, int] = {}  # file -> its slow tests, in the order first collected
    for item in items:
        slow = item.get_closest_marker("slow") is not None
        slow_tests[file_of(item)] = slow_tests.get(file_of(item), 0) + slow
    collected = {path: index for index, path in enumerate(slow_tests)}
    items.sort(key=lambda item: (-slow_tests[file_of(item)], collected[file_of(item)]))
