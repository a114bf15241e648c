"""Named starting points: a TF (normalised JSON) plus the render settings it is meant for.

The library has the size people know from Slicer (about 25) and VolView (about 30), in
three groups:

* **CT** presets are in Hounsfield units (air −1000, lung −900…−500, fat ≈ −100, water 0,
  soft tissue 20–80, contrast-filled vessels 150–500, bone 300–3000) with the domain
  [−1024, 3071] of 12-bit CT. They only make sense for data already rescaled to HU, so their
  ``modality`` is ``ct_hu`` and ``tf.presets {volume}`` marks them unfit for anything else
  (tf/modality.py decides; cthead, stored as HU + 1024 without a rescale, gets none).
* **MR** presets follow the value range (basis forms on the normalised domain): MR
  intensities have no absolute scale. Offered for every volume that is not HU CT.
* **Generic** presets follow the value range and suit any volume.

Opacities are per reference step of one voxel, so a value of 0.05 over 100 voxels of tissue
is already nearly opaque: soft-tissue opacities stay low for that reason, and surfaces
(bone, skin, iso-values) use higher ones with shading on.
"""

from __future__ import annotations

import copy
from dataclasses import dataclass
from typing import Any

from .errors import TFError
from .model import TransferFunction

#: Domain of 12-bit CT in Hounsfield units.
HU_DOMAIN = [-1024.0, 3071.0]


#: The groups of the library, in display order, and what each preset's ``modality`` means.
GROUPS = ("CT", "MR", "Generic")
MODALITIES = ("ct_hu", "mr", "any")


@dataclass(frozen=True)
class Preset:
    """A preset as ``tf.presets`` lists it: ``tf`` is normalised TF JSON, ``render`` scene render settings.

    ``modality`` says which volumes it suits (``ct_hu``: CT in Hounsfield units; ``mr``: not HU
    CT; ``any``), ``group`` where a picker lists it.
    """

    name: str
    description: str
    tf: dict[str, Any]
    render: dict[str, Any]
    group: str = "Generic"
    modality: str = "any"

    def to_json(self) -> dict[str, Any]:
        """JSON-ready copy (deep, so a caller editing it cannot change the preset)."""
        return copy.deepcopy({"name": self.name, "description": self.description, "tf": self.tf,
                              "render": self.render, "group": self.group, "modality": self.modality})


def _preset(name: str, description: str, tf: dict[str, Any], render: dict[str, Any], group: str = "Generic",
            modality: str = "any") -> Preset:
    # Through from_json so every preset is validated at import and stored in normalised form.
    assert group in GROUPS and modality in MODALITIES, (name, group, modality)
    return Preset(name, description, TransferFunction.from_json(tf).to_json(), render, group, modality)


def _points(*rows: tuple[float, tuple[float, float, float, float]]) -> list[dict[str, Any]]:
    return [{"x": x, "rgba": list(rgba)} for x, rgba in rows]


def _ct(name: str, description: str, rows: tuple, render: dict[str, Any] | None = None) -> Preset:
    """A CT preset: control points in HU over the 12-bit domain."""
    return _preset(name, description, {"points": _points(*rows), "domain": HU_DOMAIN},
                   render or {"compositing": "extinction", "shading": True}, "CT", "ct_hu")


def _basis(name: str, description: str, basis: dict[str, Any], colormap: str, render: dict[str, Any],
           group: str = "Generic", modality: str = "any") -> Preset:
    """A preset that follows the value range: a basis form (thesis Eqs. 3.20-3.23) and a colormap."""
    return _preset(name, description, {"basis": basis, "colormap": colormap}, render, group, modality)


_SHADED = {"compositing": "extinction", "shading": True}
_FLAT = {"compositing": "extinction", "shading": False}
_CLEAR = (-1024, (0.0, 0.0, 0.0, 0.0))

_ALL = (
    # -- CT in Hounsfield units ---------------------------------------------------------------------
    _ct("ct-bone", "CT in Hounsfield units: bone opaque and ivory, soft tissue and air transparent",
        (_CLEAR, (150, (0.55, 0.25, 0.15, 0.0)), (300, (0.88, 0.60, 0.29, 0.35)), (1000, (1.0, 0.94, 0.85, 0.85)),
         (3071, (1.0, 1.0, 1.0, 0.95)))),
    _ct("ct-bone-dense", "CT: only dense bone (cortex, teeth) from 500 HU, less noise from trabecular bone and contrast",
        (_CLEAR, (450, (0.9, 0.82, 0.68, 0.0)), (700, (1.0, 0.95, 0.85, 0.6)), (3071, (1.0, 1.0, 1.0, 0.9)))),
    _ct("ct-soft-tissue", "CT in Hounsfield units: translucent red-brown soft tissue, faint fat, brighter bone",
        (_CLEAR, (-200, (0.55, 0.25, 0.15, 0.0)), (-80, (0.80, 0.60, 0.45, 0.004)), (20, (0.75, 0.30, 0.22, 0.015)),
         (80, (0.90, 0.45, 0.35, 0.03)), (300, (1.0, 0.90, 0.80, 0.15)), (3071, (1.0, 1.0, 1.0, 0.30)))),
    _ct("ct-skin", "CT: the skin surface where air meets tissue (−500…0 HU), shaded like a photograph",
        (_CLEAR, (-600, (0.80, 0.55, 0.45, 0.0)), (-300, (0.93, 0.72, 0.62, 0.12)), (0, (0.95, 0.76, 0.66, 0.35)),
         (300, (0.96, 0.82, 0.74, 0.4)), (3071, (1.0, 1.0, 1.0, 0.5)))),
    _ct("ct-muscle", "CT: red muscle (40–80 HU) with faint yellow fat and white bone",
        (_CLEAR, (-150, (0.5, 0.3, 0.1, 0.0)), (-90, (0.95, 0.85, 0.45, 0.003)), (-30, (0.8, 0.5, 0.3, 0.0)),
         (40, (0.70, 0.15, 0.10, 0.02)), (80, (0.85, 0.25, 0.15, 0.05)), (250, (0.9, 0.8, 0.7, 0.1)),
         (600, (1.0, 0.97, 0.9, 0.5)), (3071, (1.0, 1.0, 1.0, 0.8)))),
    _ct("ct-fat", "CT: fat only (−150…−50 HU), yellow, with a faint bone outline for orientation",
        (_CLEAR, (-200, (0.9, 0.85, 0.3, 0.0)), (-100, (1.0, 0.9, 0.35, 0.03)), (-40, (1.0, 0.9, 0.4, 0.0)),
         (350, (1.0, 1.0, 1.0, 0.0)), (700, (1.0, 1.0, 1.0, 0.15)), (3071, (1.0, 1.0, 1.0, 0.2)))),
    _ct("ct-lung", "CT: lung parenchyma (−900…−500 HU) translucent pink, everything else transparent",
        (_CLEAR, (-950, (0.3, 0.4, 0.8, 0.0)), (-850, (0.9, 0.55, 0.55, 0.01)), (-600, (0.95, 0.62, 0.6, 0.03)),
         (-450, (0.9, 0.5, 0.5, 0.0)), (3071, (1.0, 1.0, 1.0, 0.0)))),
    _ct("ct-vessels", "CT angiography: contrast-filled vessels (150–500 HU) red, bone white",
        (_CLEAR, (120, (0.6, 0.1, 0.05, 0.0)), (180, (0.85, 0.15, 0.10, 0.3)), (400, (1.0, 0.40, 0.30, 0.6)),
         (600, (1.0, 0.90, 0.80, 0.25)), (1200, (1.0, 1.0, 1.0, 0.5)), (3071, (1.0, 1.0, 1.0, 0.6)))),
    _ct("ct-aorta", "CT angiography of the aorta (AAA): bright red lumen over beige bone, soft tissue hidden",
        (_CLEAR, (140, (0.7, 0.1, 0.05, 0.0)), (200, (0.95, 0.2, 0.12, 0.5)), (450, (1.0, 0.55, 0.4, 0.7)),
         (520, (0.95, 0.88, 0.75, 0.4)), (3071, (1.0, 0.98, 0.92, 0.8)))),
    _ct("ct-cardiac", "CT of the heart: brown myocardium, red contrast-filled chambers and coronaries, lilac bone",
        (_CLEAR, (-80, (0.55, 0.25, 0.15, 0.0)), (95, (0.88, 0.60, 0.29, 0.01)), (180, (1.0, 0.94, 0.95, 0.06)),
         (260, (0.62, 0.0, 0.0, 0.3)), (3071, (0.83, 0.66, 1.0, 0.45)))),
    _ct("ct-teeth", "CT: enamel and dense bone above 1200 HU (dental, implants)",
        (_CLEAR, (1200, (0.9, 0.85, 0.7, 0.0)), (1800, (1.0, 0.97, 0.9, 0.6)), (3071, (1.0, 1.0, 1.0, 0.95)))),
    _ct("ct-mip", "CT maximum intensity projection: grey from −200 to 1500 HU (bone and contrast bright)",
        ((-1024, (0.0, 0.0, 0.0, 0.0)), (-200, (0.0, 0.0, 0.0, 0.0)), (1500, (1.0, 1.0, 1.0, 1.0)),
         (3071, (1.0, 1.0, 1.0, 1.0))), {"compositing": "mip", "shading": False}),
    _ct("ct-minip", "CT minimum intensity projection (airways, lung): air dark, tissue grey, padding transparent",
        ((-1024, (0.0, 0.0, 0.0, 0.0)), (-980, (0.05, 0.05, 0.05, 0.8)), (-500, (0.5, 0.5, 0.5, 1.0)),
         (100, (1.0, 1.0, 1.0, 1.0)), (3071, (1.0, 1.0, 1.0, 1.0))), {"compositing": "minip", "shading": False}),
    _ct("ct-xray", "CT as a radiograph: the average along each ray, grey from water to bone",
        ((-1024, (0.0, 0.0, 0.0, 0.0)), (0, (0.25, 0.25, 0.25, 0.25)), (1500, (1.0, 1.0, 1.0, 1.0)),
         (3071, (1.0, 1.0, 1.0, 1.0))), {"compositing": "average", "shading": False}),
    # -- MR (relative intensities) ------------------------------------------------------------------
    _basis("mr-default", "MR: a shaded ramp over the upper 90 % of the intensities, black to ivory",
           {"kind": "ramp", "a": 0.1, "b": 1.0, "c": 0.0, "m": 0.3}, "ct", _SHADED, "MR", "mr"),
    _basis("mr-t1-brain", "MR T1: bright white matter and fat as a soft surface, grey matter faint",
           {"kind": "ramp_gaussian", "ramp": {"a": 0.55, "b": 1.0, "c": 0.0, "m": 0.6},
            "gaussian": {"mu": 0.4, "sigma": 0.08, "a": 0.03, "b": 0.0}}, "ct", _SHADED, "MR", "mr"),
    _basis("mr-t2-brain", "MR T2: fluid (bright) as blue-white shells, tissue faint",
           {"kind": "double_gaussian", "g1": {"mu": 0.35, "sigma": 0.08, "a": 0.02, "b": 0.0},
            "g2": {"mu": 0.8, "sigma": 0.1, "a": 0.25, "b": 0.0}}, "cool-warm", _SHADED, "MR", "mr"),
    _basis("mr-angio", "MR angiography: only the brightest 40 % (flowing blood), hot colours",
           {"kind": "ramp", "a": 0.6, "b": 1.0, "c": 0.0, "m": 2.0}, "hot", _SHADED, "MR", "mr"),
    _basis("mr-mip", "MR maximum intensity projection, grey",
           {"kind": "ramp", "a": 0.05, "b": 1.0, "c": 0.0, "m": 1.0 / 0.95}, "grayscale",
           {"compositing": "mip", "shading": False}, "MR", "mr"),
    _basis("mr-skin", "MR: the head's outer surface (the first intensities above the background)",
           {"kind": "ramp", "a": 0.06, "b": 0.2, "c": 0.0, "m": 3.0}, "ct", _SHADED, "MR", "mr"),
    # -- generic (any volume; the value range decides) ----------------------------------------------
    _basis("ramp-grayscale", "opacity ramp (Eq. 3.21) over the upper 80% of the value range, grey",
           {"kind": "ramp", "a": 0.2, "b": 1.0, "c": 0.0, "m": 0.25}, "grayscale", _FLAT),
    _basis("ramp-magma", "shaded opacity ramp over the upper 70 % of the range, magma colours",
           {"kind": "ramp", "a": 0.3, "b": 1.0, "c": 0.0, "m": 0.6}, "magma", _SHADED),
    _basis("mip-grayscale", "maximum intensity projection, linear grey ramp over the value range",
           {"kind": "ramp", "a": 0.0, "b": 1.0, "c": 0.0, "m": 1.0}, "grayscale", {"compositing": "mip", "shading": False}),
    _basis("minip-grayscale", "minimum intensity projection, linear grey ramp over the value range",
           {"kind": "ramp", "a": 0.0, "b": 1.0, "c": 0.0, "m": 1.0}, "grayscale",
           {"compositing": "minip", "shading": False}),
    _basis("average-grayscale", "average along each ray (a radiograph), grey",
           {"kind": "ramp", "a": 0.0, "b": 1.0, "c": 0.0, "m": 1.0}, "grayscale",
           {"compositing": "average", "shading": False}),
    _basis("gaussian-viridis", "one Gaussian hot spot (Eq. 3.20) at the middle of the value range, viridis",
           {"kind": "gaussian", "mu": 0.5, "sigma": 0.12, "a": 0.4, "b": 0.0}, "viridis", _SHADED),
    _basis("iso-surface", "one opaque iso-value at 40 % of the range (a narrow Gaussian), shaded, cool-warm",
           {"kind": "gaussian", "mu": 0.4, "sigma": 0.02, "a": 0.9, "b": 0.0}, "cool-warm", _SHADED),
    _basis("shells-rainbow", "two thin iso-value shells (double Gaussian, Eq. 3.22) in distinct hues, like the nucleon pictures",
           {"kind": "double_gaussian", "g1": {"mu": 0.3, "sigma": 0.025, "a": 0.3, "b": 0.0},
            "g2": {"mu": 0.7, "sigma": 0.025, "a": 0.8, "b": 0.0}}, "rainbow", _SHADED),
    _basis("two-materials", "a ramp with a Gaussian accent (Eq. 3.23): the dense part opaque, one middle range glowing",
           {"kind": "ramp_gaussian", "ramp": {"a": 0.65, "b": 1.0, "c": 0.0, "m": 1.5},
            "gaussian": {"mu": 0.35, "sigma": 0.05, "a": 0.08, "b": 0.0}}, "viridis", _SHADED),
    _basis("glow-hot", "emission-like glow: a faint ramp over the whole range in hot colours, unshaded",
           {"kind": "ramp", "a": 0.1, "b": 1.0, "c": 0.0, "m": 0.08}, "hot", _FLAT),
)

#: name → preset, in display order (by group).
PRESETS: dict[str, Preset] = {p.name: p for g in GROUPS for p in _ALL if p.group == g}
assert len(PRESETS) == len(_ALL), "preset names must be unique"


def preset_for(name: str) -> Preset:
    """The preset called ``name``.

    Raises:
        TFError: unknown name, with path ``/preset`` (as when a TF's JSON names it).
    """
    try:
        return PRESETS[name]
    except KeyError:
        raise TFError(f"unknown preset {name!r}; expected one of {sorted(PRESETS)}", "/preset") from None
