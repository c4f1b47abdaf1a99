"""Test configuration: x64 on for the reference comparisons.

The package itself never touches JAX's configuration; the tests enable x64 so that float64
inputs stay float64. float32 tests pass float32 arrays explicitly.
"""

import os

import jax

os.environ["FRESNEL_FIT_CACHE_DIR"] = ""  # the CLI's compilation cache stays off in tests

jax.config.update("jax_enable_x64", True)
