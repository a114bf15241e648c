"""Named starting points: a TF (normalised JSON) plus the render settings it is meant for.

Presets without a ``domain`` follow the volume's value range, so they suit any
dataset; the CT presets are in Hounsfield units (air −1000, fat ≈ −100, water 0,
soft tissue 20–80, bone 300–3000) with the domain [−1024, 3071] of 12-bit CT,
and only make sense for data already rescaled to HU. Opacities are per
reference step of one voxel, so a value of 0.05 over 100 voxels of tissue is
already nearly opaque; the soft-tissue preset keeps them low for that reason.
"""

from __future__ import annotations

import copy
from dataclasses import dataclass
from typing import Any

from .errors import TFError
from .model import TransferFunction

#: Domain of 12-bit CT in Hounsfield units.
HU_DOMAIN = [-1024.0, 3071.0]


@dataclass(frozen=True)
class Preset:
    """A preset as ``tf.presets`` lists it: ``tf`` is normalised TF JSON, ``render`` scene render settings."""

    name: str
    description: str
    tf: dict[str, Any]
    render: dict[str, Any]

    def to_json(self) -> dict[str, Any]:
        """JSON-ready copy (deep, so a caller editing it cannot change the preset)."""
        return copy.deepcopy({"name": self.name, "description": self.description, "tf": self.tf,
                              "render": self.render})


def _preset(name: str, description: str, tf: dict[str, Any], render: dict[str, Any]) -> Preset:
    # Through from_json so every preset is validated at import and stored in normalised form.
    return Preset(name, description, TransferFunction.from_json(tf).to_json(), render)


def _points(*rows: tuple[float, tuple[float, float, float, float]]) -> list[dict[str, Any]]:
    return [{"x": x, "rgba": list(rgba)} for x, rgba in rows]


_ALL = (
    _preset(
        "ct-bone",
        "CT in Hounsfield units: bone opaque and ivory, soft tissue and air transparent",
        {"points": _points((-1024, (0.0, 0.0, 0.0, 0.0)), (150, (0.55, 0.25, 0.15, 0.0)),
                           (300, (0.88, 0.60, 0.29, 0.35)), (1000, (1.0, 0.94, 0.85, 0.85)),
                           (3071, (1.0, 1.0, 1.0, 0.95))),
         "domain": HU_DOMAIN},
        {"compositing": "extinction", "shading": True},
    ),
    _preset(
        "ct-soft-tissue",
        "CT in Hounsfield units: translucent red-brown soft tissue, faint fat, brighter bone",
        {"points": _points((-1024, (0.0, 0.0, 0.0, 0.0)), (-200, (0.55, 0.25, 0.15, 0.0)),
                           (-80, (0.80, 0.60, 0.45, 0.004)), (20, (0.75, 0.30, 0.22, 0.015)),
                           (80, (0.90, 0.45, 0.35, 0.03)), (300, (1.0, 0.90, 0.80, 0.15)),
                           (3071, (1.0, 1.0, 1.0, 0.30))),
         "domain": HU_DOMAIN},
        {"compositing": "extinction", "shading": True},
    ),
    _preset(
        "mip-grayscale",
        "maximum intensity projection, linear grey ramp over the value range",
        {"basis": {"kind": "ramp", "a": 0.0, "b": 1.0, "c": 0.0, "m": 1.0}, "colormap": "grayscale"},
        {"compositing": "mip", "shading": False},
    ),
    _preset(
        "ramp-grayscale",
        "opacity ramp (Eq. 3.21) over the upper 80% of the value range, grey",
        {"basis": {"kind": "ramp", "a": 0.2, "b": 1.0, "c": 0.0, "m": 0.25}, "colormap": "grayscale"},
        {"compositing": "extinction", "shading": False},
    ),
    _preset(
        "gaussian-viridis",
        "one Gaussian hot spot (Eq. 3.20) at the middle of the value range, viridis",
        {"basis": {"kind": "gaussian", "mu": 0.5, "sigma": 0.12, "a": 0.4, "b": 0.0}, "colormap": "viridis"},
        {"compositing": "extinction", "shading": True},
    ),
    _preset(
        "shells-rainbow",
        "two thin iso-value shells (double Gaussian, Eq. 3.22) in distinct hues, like the nucleon pictures",
        {"basis": {"kind": "double_gaussian",
                   "g1": {"mu": 0.3, "sigma": 0.025, "a": 0.3, "b": 0.0},
                   "g2": {"mu": 0.7, "sigma": 0.025, "a": 0.8, "b": 0.0}},
         "colormap": "rainbow"},
        {"compositing": "extinction", "shading": True},
    ),
)

#: name → preset, in display order.
PRESETS: dict[str, Preset] = {p.name: p for p in _ALL}


def preset_for(name: str) -> Preset:
    """The preset called ``name``.

    Raises:
        TFError: unknown name, with path ``/preset`` (as when a TF's JSON names it).
    """
    try:
        return PRESETS[name]
    except KeyError:
        raise TFError(f"unknown preset {name!r}; expected one of {sorted(PRESETS)}", "/preset") from None
