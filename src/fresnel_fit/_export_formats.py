"""The files of ``export``: a MaterialX document, a Mitsuba 3 BSDF (XML and ``load_dict``
dict) and an OpenPBR parameter set (JSON), from numbers already reduced by ``_export``.

Numbers are written with 9 significant digits, so that every float32 (the renderers'
precision) reads back unchanged.
"""

from __future__ import annotations

import functools
import json
import re
import xml.etree.ElementTree as ElementTree
from collections.abc import Sequence
from typing import Any

import numpy as np

__all__ = [
    "MITSUBA_NM",
    "MTLX_COLOURSPACES",
    "check_materialx",
    "identifier",
    "materialx_text",
    "mitsuba_dict",
    "mitsuba_nodes",
    "mitsuba_text",
    "number",
    "openpbr_text",
]

#: MaterialX's names of the colourspaces: the document's ``colorspace``.
MTLX_COLOURSPACES = {"sRGB": "lin_rec709", "ACEScg": "acescg"}
#: The wavelengths a Mitsuba spectral variant samples (its MI_CIE_MIN, MI_CIE_MAX).
MITSUBA_NM = (360.0, 830.0)


def number(x: Any) -> str:
    return format(float(x), ".9g")


def _written(x: Any) -> float:
    """The number as the files hold it, so that a dict and its XML load alike."""
    return float(number(x))


def _vector(values: Sequence[float]) -> str:
    return ", ".join(number(v) for v in values)


def identifier(name: str) -> str:
    """``name`` as an XML/MaterialX identifier: letters, digits and ``_``, not a digit first."""
    valid = re.sub(r"[^A-Za-z0-9_]", "_", name.strip()) or "material"
    return f"m_{valid}" if valid[0].isdigit() else valid


# --- MaterialX ------------------------------------------------------------------------------
def _materialx() -> Any:
    try:
        import MaterialX
    except ImportError:
        raise ValueError(
            "format 'mtlx' needs the materialx package: pip install materialx"
        ) from None
    return MaterialX


@functools.cache
def _standard_library() -> Any:
    mx = _materialx()
    library = mx.createDocument()
    mx.loadLibraries(mx.getDefaultDataLibraryFolders(), mx.getDefaultDataSearchPath(), library)
    return library


def check_materialx(text: str) -> None:
    """Raise ``ValueError`` unless ``text`` reads back as a document that ``validate()``
    accepts against MaterialX's standard libraries, each node matching a definition
    (validate() alone lets a node of an unknown kind through)."""
    mx = _materialx()
    document = mx.createDocument()
    mx.readFromXmlString(document, text)
    document.importLibrary(_standard_library())
    valid, message = document.validate()
    undefined = [node.getName() for node in document.getNodes() if node.getNodeDef() is None]
    if not valid or undefined:
        raise ValueError(f"MaterialX document invalid: {message.strip() or undefined}")


def materialx_text(name: str, colourspace: str, node: str, inputs: dict[str, Any]) -> str:
    """A document with one BSDF ``node`` (its float, vector2 and color3 ``inputs``) behind a
    ``surface`` shader and a ``surfacematerial`` named ``name``; checked before it is
    returned."""
    mx = _materialx()
    document = mx.createDocument()
    document.setColorSpace(MTLX_COLOURSPACES[colourspace])
    base = identifier(name)
    bsdf = document.addNode(node, f"{base}_bsdf", "BSDF")
    for key, value in inputs.items():
        kind = "float" if np.ndim(value) == 0 else {2: "vector2", 3: "color3"}[len(value)]
        bsdf.addInput(key, kind).setValueString(
            number(value) if kind == "float" else _vector(value)
        )
    surface = document.addNode("surface", f"{base}_surface", "surfaceshader")
    surface.addInput("bsdf", "BSDF").setConnectedNode(bsdf)
    document.addMaterialNode(base, surface)
    text: str = mx.writeToXmlString(document)
    check_materialx(text)
    return text


# --- Mitsuba 3 ------------------------------------------------------------------------------
def mitsuba_nodes(wavelength_nm: np.ndarray, values: np.ndarray) -> tuple[np.ndarray, ...]:
    """A spectrum on Mitsuba's whole range: the points inside, and its ends interpolated or
    held constant beyond the data (as the colour pipeline holds them); Mitsuba reads an
    irregular spectrum as 0 outside its points."""
    low, high = MITSUBA_NM
    inside = wavelength_nm[(wavelength_nm > low) & (wavelength_nm < high)]
    nodes = np.concatenate([[low], inside, [high]])
    return nodes, np.interp(nodes, wavelength_nm, values)


def _mitsuba_value(kind: str, values: Any) -> Any:
    """One parameter of the dict: a spectrum's ``(wavelength, value)`` pairs, an RGB
    triple, or a float (a spectrum of zeros, which Mitsuba refuses as a distribution)."""
    if kind == "float":
        return _written(values)
    if kind == "rgb":
        return {"type": "rgb", "value": [_written(v) for v in values]}
    pairs = [(_written(w), _written(v)) for w, v in zip(*values, strict=True)]
    return {"type": "spectrum", "value": pairs}


def mitsuba_dict(eta: tuple[str, Any], k: tuple[str, Any]) -> dict[str, Any]:
    """A smooth ``conductor`` for ``mitsuba.load_dict``; ``eta`` and ``k`` as
    ``(kind, values)`` with kind ``"spectrum"`` (``(wavelengths, values)``), ``"rgb"`` or
    ``"float"``."""
    return {"type": "conductor", "eta": _mitsuba_value(*eta), "k": _mitsuba_value(*k)}


def mitsuba_text(name: str, bsdf: dict[str, Any]) -> str:
    """The dict as a Mitsuba 3 XML ``<bsdf>`` (a file ``mitsuba.load_file`` reads, or a
    scene ``<include>``s and refers to by ``id``)."""
    root = ElementTree.Element(
        "bsdf", {"version": "3.0.0", "type": bsdf["type"], "id": identifier(name)}
    )
    for key in ("eta", "k"):
        value = bsdf[key]
        if isinstance(value, float):
            ElementTree.SubElement(root, "float", {"name": key, "value": number(value)})
        elif value["type"] == "rgb":
            ElementTree.SubElement(root, "rgb", {"name": key, "value": _vector(value["value"])})
        else:
            pairs = ", ".join(f"{number(w)}:{number(v)}" for w, v in value["value"])
            ElementTree.SubElement(root, "spectrum", {"name": key, "value": pairs})
    ElementTree.indent(root)
    return ElementTree.tostring(root, encoding="unicode") + "\n"


# --- OpenPBR --------------------------------------------------------------------------------
def openpbr_text(parameters: dict[str, Any]) -> str:
    """The parameters as JSON: lists for colours, numbers as written elsewhere."""

    def rounded(value: Any) -> Any:
        if isinstance(value, str):
            return value
        if np.ndim(value):
            return [_written(v) for v in value]
        return _written(value)

    return json.dumps({key: rounded(value) for key, value in parameters.items()}, indent=2) + "\n"
