"""Test configuration: x64 on for the reference comparisons, and one compilation cache per run.

The package itself never touches JAX's configuration; the tests enable x64 so that float64
inputs stay float64. float32 tests pass float32 arrays explicitly.
"""

import os
import shutil
import tempfile

import jax
import pytest

jax.config.update("jax_enable_x64", True)


def pytest_configure(config: pytest.Config) -> None:
    """A compilation cache shared by the run's processes (pytest-xdist's workers, the CLI in
    process and in subprocesses): a program compiled in one is loaded, not compiled again, in
    the others. A new, empty folder each run, so every run still compiles everything once."""
    if not hasattr(config, "workerinput"):  # the controller, or a run without workers
        folder = tempfile.mkdtemp(prefix="fresnel-fit-tests-jax-cache-")
        # inherited by workers and subprocesses: the CLI's variable, and JAX's own for the
        # processes that only import the library (notebooks' kernels, the two-process test)
        os.environ["FRESNEL_FIT_CACHE_DIR"] = os.environ["JAX_COMPILATION_CACHE_DIR"] = folder
        os.environ[_MIN_TIME] = "0"
        config.stash[_CACHE] = folder
    folder = os.environ["FRESNEL_FIT_CACHE_DIR"]
    jax.config.update("jax_compilation_cache_dir", folder)  # type: ignore[no-untyped-call]
    # every program, however quick to compile: the workers compile many of the same ones
    jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.0)  # type: ignore[no-untyped-call]


def pytest_unconfigure(config: pytest.Config) -> None:
    folder = config.stash.get(_CACHE, None)
    if folder:
        shutil.rmtree(folder, ignore_errors=True)


_CACHE = pytest.StashKey[str]()
_MIN_TIME = "JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS"
