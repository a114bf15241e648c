"""Transfer functions: the TF model and its JSON form, the thesis's basis functions, colormaps, presets."""

from .basis import BASIS_KINDS, Basis, DoubleGaussian, Gaussian, Ramp, RampGaussian, basis_from_json, opacity
from .colormaps import COLORMAPS, Colormap, colormap
from .errors import TFError
from .model import ControlPoint, GradientOpacity, TransferFunction, as_points
from .presets import PRESETS, Preset, preset_for

__all__ = [
    "BASIS_KINDS", "Basis", "COLORMAPS", "Colormap", "ControlPoint", "DoubleGaussian", "Gaussian", "GradientOpacity", "PRESETS",
    "Preset", "Ramp", "RampGaussian", "TFError", "TransferFunction", "as_points", "basis_from_json", "colormap",
    "opacity", "preset_for",
]
