"""The TOML form of a :class:`~fresnel_fit.Stack` (schema in docs/stacks.md).

::

    ambient = "air"                      # a name, a number, or a medium table
    substrate = "bk7"
    [[layer]]
    name = "oxide"                       # optional; parameters are "oxide.thickness_nm", ...
    material = "SiO2"                    # or n = 1.46 (k = 0.01), or dispersion = "cauchy"
    thickness_nm = {start = 100, min = 0, max = 500, free = true}
    [[layer]]
    dispersion = "cauchy"
    coefficients = {A = 1.45, B = 0.0036, C = 0}
    thickness_nm = 1e6
    incoherent = true

A medium is a library name (:func:`fresnel_fit.materials.names`), ``"air"``, a number, or a
table with exactly one of ``material``, ``n`` (and ``k``), or ``dispersion`` (a name that
:func:`fresnel_fit.dispersion.from_spec` takes) with ``coefficients``. Any number may be a
table ``{start, min, max, free}`` (``free`` defaults to true; ``free = false`` holds the
start). Bad input raises one line of :class:`ValueError` naming the file, the key and the fix.
"""

from __future__ import annotations

import math
import tomllib
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any, TypeVar

from ..dispersion import from_spec
from ._describe import Layer, Medium, Stack, StackParameter, Value

__all__ = ["stack_from_toml"]

_TOP = {"ambient", "substrate", "layer"}
_MEDIUM = {"material", "n", "k", "dispersion", "coefficients"}
_LAYER = _MEDIUM | {"thickness_nm", "incoherent", "name"}
_PARAMETER = {"start", "min", "max", "free"}
T = TypeVar("T")
_PARAMETER_FIX = "write a number or a table {start = 100, min = 0, max = 500, free = true}"


class _Reader:
    """Reads one document, naming ``origin`` (the file, or ``<text>``) in every error."""

    def __init__(self, origin: str) -> None:
        self.origin = origin

    def fail(self, key: str, problem: str, fix: str) -> ValueError:
        return ValueError(f"{self.origin}: {key}: {problem}; {fix}")

    def number(self, key: str, raw: Any) -> Value:
        if isinstance(raw, bool) or not isinstance(raw, (int, float, dict)):
            raise self.fail(key, f"expected a number, got {raw!r}", _PARAMETER_FIX)
        if not isinstance(raw, dict):
            return self.finite(key, raw)
        unknown = set(raw) - _PARAMETER
        if unknown:
            raise self.fail(key, f"unknown key {sorted(unknown)[0]!r}", _PARAMETER_FIX)
        if "start" not in raw:
            raise self.fail(key, "a parameter table needs start", _PARAMETER_FIX)
        bounds = {}
        for part, default in (("start", None), ("min", -math.inf), ("max", math.inf)):
            value = raw.get(part, default)
            if isinstance(value, bool) or not isinstance(value, (int, float)):
                raise self.fail(
                    f"{key}.{part}", f"expected a number, got {value!r}", _PARAMETER_FIX
                )
            # a bound may be open (inf); nothing may be nan, and a start must be a value
            if math.isnan(value) or (part == "start" and math.isinf(value)):
                self.finite(f"{key}.{part}", value)
            bounds[part] = float(value)
        free = raw.get("free", True)
        if not isinstance(free, bool):
            raise self.fail(f"{key}.free", f"expected true or false, got {free!r}", "free = true")
        try:
            return StackParameter(bounds["start"], bounds["min"], bounds["max"], free)
        except ValueError as error:
            raise self.fail(key, str(error), "give min <= start <= max") from None

    def finite(self, key: str, raw: float) -> float:
        """A number TOML read that is a value: ``nan``, ``inf`` and ``1e400`` (read as inf)
        are not."""
        value = float(raw)
        if not math.isfinite(value):
            raise self.fail(key, f"{raw!r} is not a finite number", "give a number")
        return value

    def medium(self, key: str, raw: Any) -> Medium:
        if isinstance(raw, bool):
            raise self.fail(key, f"expected a medium, got {raw!r}", 'write "air", 1.5 or a table')
        if isinstance(raw, (int, float)):
            index = self.finite(key, raw)
            return self.guard(key, lambda: Medium.of(index), "give an index n > 0")
        if isinstance(raw, str):
            return self.guard(key, lambda: Medium.of(raw), "use a name of fresnel_fit.materials")
        if not isinstance(raw, dict):
            raise self.fail(key, f"expected a medium, got {raw!r}", 'write "air", 1.5 or a table')
        return self.medium_table(key, raw)

    def medium_table(self, key: str, raw: Mapping[str, Any]) -> Medium:
        sources = [s for s in ("material", "n", "dispersion") if s in raw]
        if len(sources) != 1:
            raise self.fail(
                key,
                f"found {sources or 'none'} of material, n, dispersion",
                'give exactly one, e.g. material = "SiO2" or n = 1.46',
            )
        if "coefficients" in raw and "dispersion" not in raw:
            raise self.fail(
                f"{key}.coefficients", "given without dispersion", 'add dispersion = "cauchy"'
            )
        if "k" in raw and "n" not in raw:
            raise self.fail(f"{key}.k", "given without n", "add n = ...")
        if "material" in raw:
            name = raw["material"]
            if not isinstance(name, str):
                raise self.fail(
                    f"{key}.material", f"expected a name, got {name!r}", 'material = "SiO2"'
                )
            return self.guard(
                f"{key}.material", lambda: Medium.of(name), "use a name of fresnel_fit.materials"
            )
        if "n" in raw:
            n, k = self.number(f"{key}.n", raw["n"]), self.number(f"{key}.k", raw.get("k", 0.0))
            return self.guard(key, lambda: Medium(n=n, k=k), "give n > 0 and k >= 0")
        spec = raw["dispersion"]
        if not isinstance(spec, str):
            raise self.fail(
                f"{key}.dispersion", f"expected a name, got {spec!r}", 'dispersion = "cauchy"'
            )
        model = self.guard(
            f"{key}.dispersion", lambda: from_spec(spec), "use a name of fresnel_fit.dispersion"
        )
        coefficients = raw.get("coefficients", {})
        if not isinstance(coefficients, dict):
            raise self.fail(
                f"{key}.coefficients", "expected a table", "coefficients = {A = 1.45, B = 0.0036}"
            )
        values = {c: self.number(f"{key}.coefficients.{c}", v) for c, v in coefficients.items()}
        fix = f"give coefficients = {{{', '.join(f'{p} = ...' for p in model.names)}}}"
        return self.guard(
            f"{key}.coefficients", lambda: Medium(dispersion=model, coefficients=values), fix
        )

    def layer(self, j: int, raw: Any) -> Layer:
        key = f"layer[{j}]"
        if not isinstance(raw, dict):
            raise self.fail(
                key, "expected a table", "write [[layer]] with material and thickness_nm"
            )
        unknown = set(raw) - _LAYER
        if unknown:
            raise self.fail(
                f"{key}.{sorted(unknown)[0]}", "unknown key", f"use {', '.join(sorted(_LAYER))}"
            )
        if "thickness_nm" not in raw:
            raise self.fail(key, "no thickness_nm", "add thickness_nm = 100 (nm)")
        thickness = self.number(f"{key}.thickness_nm", raw["thickness_nm"])
        lowest = thickness.min if isinstance(thickness, StackParameter) else thickness
        if isinstance(lowest, float) and lowest < 0 and not isinstance(thickness, StackParameter):
            raise self.fail(f"{key}.thickness_nm", f"{lowest:g} < 0", "give a thickness >= 0 nm")
        incoherent = raw.get("incoherent", False)
        if not isinstance(incoherent, bool):
            raise self.fail(
                f"{key}.incoherent",
                f"expected true or false, got {incoherent!r}",
                "incoherent = true",
            )
        name = raw.get("name")
        if name is not None and (not isinstance(name, str) or not name.isidentifier()):
            raise self.fail(
                f"{key}.name", f"expected an identifier, got {name!r}", 'name = "oxide"'
            )
        medium_raw = {k: v for k, v in raw.items() if k in _MEDIUM}
        medium = self.medium_table(key, medium_raw)
        return self.guard(
            key, lambda: Layer(medium, thickness, incoherent, name), "give a thickness >= 0 nm"
        )

    def guard(self, key: str, make: Callable[[], T], fix: str) -> T:
        try:
            return make()
        except (KeyError, ValueError) as error:
            message = error.args[0] if error.args else str(error)
            raise self.fail(key, str(message), fix) from None

    def stack(self, doc: Mapping[str, Any]) -> Stack:
        unknown = set(doc) - _TOP
        if unknown:
            key = sorted(unknown)[0]
            raise self.fail(key, "unknown key", "use ambient, substrate and [[layer]] tables")
        for part in ("ambient", "substrate"):
            if part not in doc:
                raise self.fail(
                    part, "missing", f'add {part} = "air" (a name, a number or a table)'
                )
        raw_layers = doc.get("layer", [])
        if not isinstance(raw_layers, list):
            raise self.fail("layer", "expected an array of tables", "write each layer as [[layer]]")
        layers = [self.layer(j, raw) for j, raw in enumerate(raw_layers)]
        ambient = self.medium("ambient", doc["ambient"])
        substrate = self.medium("substrate", doc["substrate"])
        return self.guard(
            "layer", lambda: Stack(ambient, layers, substrate), "give each layer its own name"
        )


def stack_from_toml(source: str | Path) -> Stack:
    """A :class:`~fresnel_fit.Stack` from a TOML file (a path) or TOML text."""
    if isinstance(source, Path) or ("\n" not in source and source.strip().endswith(".toml")):
        path = Path(source)
        origin = str(path)
        try:
            text = path.read_text(encoding="utf-8")
        except OSError as error:
            raise ValueError(f"{origin}: cannot read: {error.strerror}; check the path") from None
    else:
        origin, text = "<text>", source
    try:
        doc = tomllib.loads(text)
    except tomllib.TOMLDecodeError as error:
        raise ValueError(f"{origin}: not TOML ({error}); check the syntax there") from None
    return _Reader(origin).stack(doc)
