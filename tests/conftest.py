"""Set-up for the whole suite: JAX's compilation cache in a temporary directory.

``import caresser_gym`` turns on JAX's persistent compilation cache in the user's cache
directory (:mod:`caresser_gym._jax`). The suite must not write there, so it gets a fresh
directory of its own before anything imports caresser_gym; the commands and examples that the
tests start inherit it (and skip compiling what an earlier one compiled). It is removed at the
end of the session.

Property-based tests (hypothesis) run derandomized: the same examples on every run, so that a CI
run is reproducible. ``HYPOTHESIS_PROFILE=explore`` searches with fresh random examples instead
(what to run by hand to look for new failures).
"""

from __future__ import annotations

import atexit
import os
import shutil
import tempfile

from hypothesis import settings

_CACHE = tempfile.mkdtemp(prefix="caresser-test-jax-cache-")
os.environ["CARESSER_JAX_CACHE_DIR"] = _CACHE
atexit.register(shutil.rmtree, _CACHE, ignore_errors=True)

settings.register_profile("reproducible", derandomize=True, print_blob=True)
settings.register_profile("explore", derandomize=False, print_blob=True)
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "reproducible"))
