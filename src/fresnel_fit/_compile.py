"""How the library's programs are compiled: the XLA options each one gets, in one place.

On CPU every program is compiled for vectors of up to 512 bits. XLA's own default is 256,
but LLVM never uses wider vectors than the processor has, so a processor without AVX-512
gets the same code either way, and one with it gets twice the lanes per instruction.
``FRESNEL_FIT_CPU_VECTOR_WIDTH=256`` restores XLA's choice, e.g. on a processor whose
clock drops under 512-bit instructions.

The options belong to the library's own programs. A program of the user's that calls a
library function compiles with the user's options (``XLA_FLAGS`` sets them process-wide).
Other backends get XLA's defaults.
"""

from __future__ import annotations

import functools
import os
from collections.abc import Callable
from typing import Any, TypeVar, cast, overload

import jax
import numpy as np

__all__ = ["FIT_OPTIONS", "SINGLE_OPTIONS", "VECTOR_WIDTH_VARIABLE", "Jitted", "jit", "options"]

#: The environment variable that sets the widest vectors (bits) of CPU programs.
VECTOR_WIDTH_VARIABLE = "FRESNEL_FIT_CPU_VECTOR_WIDTH"
_WIDTHS = ("128", "256", "512")
R = TypeVar("R")

#: The fit programs (loops of small kernels) with XLA:CPU's classic emitter: they compile
#: in about half the time of the fusion emitters' and run at the same speed.
FIT_OPTIONS: dict[str, Any] = {"xla_cpu_use_fusion_emitters": False}
#: A one-curve fit program optimised by LLVM at level 2 of 3 and generated in two parallel
#: modules: it compiles sooner and runs no slower (docs/performance.md has the figures).
SINGLE_OPTIONS: dict[str, Any] = FIT_OPTIONS | {
    "xla_backend_optimization_level": 2,
    "xla_cpu_parallel_codegen_split_count": 2,
}


def vector_width() -> int:
    """The widest vectors (bits) of CPU programs: 512 unless the environment says else."""
    value = os.environ.get(VECTOR_WIDTH_VARIABLE, "512").strip()
    if value not in _WIDTHS:
        raise ValueError(
            f"{VECTOR_WIDTH_VARIABLE}={value!r}: choose one of {', '.join(_WIDTHS)} (bits)"
        )
    return int(value)


def options(extra: dict[str, Any] | None = None) -> dict[str, Any]:
    """A program's XLA options on the default backend: on CPU the vector width and
    ``extra``; XLA's defaults elsewhere."""
    if jax.default_backend() != "cpu":
        return {}
    return {"xla_cpu_prefer_vector_width": vector_width(), **(extra or {})}


class Jitted:
    """``fn`` jitted with :func:`options` (``extra`` added), compiled at the first call:
    the backend is known only then, and importing the library must not start one.

    Called under a transformation (``grad``, ``vmap``, or inside another ``jit``: any
    argument a tracer), ``fn`` is jitted plainly: JAX takes options only from the
    top-level program. An XLA that refuses one of the options gets XLA's defaults (the
    same program)."""

    def __init__(self, fn: Callable[..., Any], extra: dict[str, Any] | None = None, **jit: Any):
        self._fn, self._extra, self._jit_kwargs = fn, extra, jit
        self._plain = jax.jit(fn, **jit)
        self._top: Any = None
        functools.update_wrapper(self, fn)

    def _built(self) -> Any:
        chosen = options(self._extra)
        self._top = jax.jit(self._fn, compiler_options=chosen, **self._jit_kwargs)
        return self._top

    def __call__(self, *args: Any, **kwargs: Any) -> Any:
        args = tuple(_array_of_numbers(a) for a in args)
        if any(isinstance(leaf, jax.core.Tracer) for leaf in jax.tree.leaves((args, kwargs))):
            return self._plain(*args, **kwargs)
        top = self._top or self._built()
        try:
            return top(*args, **kwargs)
        except Exception as error:  # an XLA that does not know an option refuses it
            if "compile option" not in str(error):
                raise
            self._top = self._plain
            return self._plain(*args, **kwargs)

    def lower(self, *args: Any, **kwargs: Any) -> Any:
        """``jax.jit(...).lower``: the compiled program's text and memory analysis."""
        return (self._top or self._built()).lower(*args, **kwargs)


def _array_of_numbers(value: Any) -> Any:
    """A list of numbers as a numpy array, as a user means ``[0.5, 1.0]``: jit would take it
    for a pytree of scalars, which the functions' dtype rules cannot type. Anything else
    as it is."""
    if isinstance(value, list) and all(isinstance(v, (int, float, complex)) for v in value):
        return np.asarray(value)
    return value


# Typed as jax.jit is: the result keeps the return type, and takes what jit takes (numpy
# arrays and scalars for arrays).
@overload
def jit(fn: Callable[..., R], /) -> Callable[..., R]: ...
@overload
def jit(**jit_kwargs: Any) -> Callable[[Callable[..., R]], Callable[..., R]]: ...
def jit(fn: Callable[..., R] | None = None, /, **jit_kwargs: Any) -> Any:
    """``jax.jit`` with the library's options, as a decorator (bare or with ``jax.jit``'s
    keyword arguments, e.g. ``static_argnames``)."""
    if fn is None:
        return functools.partial(jit, **jit_kwargs)
    return cast(Callable[..., R], Jitted(fn, **jit_kwargs))
