"""Colormaps for basis TFs: small tables of colour stops on [0, 1], linearly interpolated in sRGB-encoded RGB.

The tables are short on purpose (a handful of stops reproduces the perceptual
maps to within a few 1/255 once interpolated) and a TF LUT samples them only at
its 256-ish entries anyway. viridis and magma are matplotlib's maps sampled at
10 evenly spaced points; hot and bone are matplotlib's piecewise-linear
definitions exactly; cool-warm is Moreland's diverging map (2009); ``ct`` is
the usual black → red-brown tissue → ivory bone ramp of CT viewers.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike


def _hex(code: str) -> tuple[float, float, float]:
    return tuple(int(code[i:i + 2], 16) / 255.0 for i in (0, 2, 4))  # type: ignore[return-value]


def _even(*codes: str) -> tuple[tuple[float, tuple[float, float, float]], ...]:
    """Stops at evenly spaced positions from hex colours."""
    n = len(codes) - 1
    return tuple((i / n, _hex(c)) for i, c in enumerate(codes))


@dataclass(frozen=True)
class Colormap:
    """A named colour ramp: ``stops`` are (position in [0, 1], (r, g, b)) with increasing positions from 0 to 1."""

    name: str
    stops: tuple[tuple[float, tuple[float, float, float]], ...]

    def __call__(self, t: ArrayLike) -> np.ndarray:
        """RGB (float64, shape ``t.shape + (3,)``) at positions ``t``; positions outside [0, 1] take the end colours."""
        t = np.clip(np.asarray(t, dtype=np.float64), 0.0, 1.0)
        pos = np.array([p for p, _ in self.stops])
        rgb = np.array([c for _, c in self.stops])
        return np.stack([np.interp(t, pos, rgb[:, k]) for k in range(3)], axis=-1)


_MAPS = (
    Colormap("grayscale", ((0.0, (0.0, 0.0, 0.0)), (1.0, (1.0, 1.0, 1.0)))),
    Colormap("viridis", _even("440154", "482878", "3e4989", "31688e", "26828e",
                              "1f9e89", "35b779", "6ece58", "b5de2b", "fde725")),
    Colormap("magma", _even("000004", "180f3d", "440f76", "721f81", "9e2f7f",
                            "cd4071", "f1605d", "fd9668", "feca8d", "fcfdbf")),
    Colormap("hot", ((0.0, (0.0416, 0.0, 0.0)), (0.365079, (1.0, 0.0, 0.0)),
                     (0.746032, (1.0, 1.0, 0.0)), (1.0, (1.0, 1.0, 1.0)))),
    Colormap("cool-warm", _even("3b4cc0", "8db0fe", "dddddd", "f49a7b", "b40426")),
    Colormap("bone", ((0.0, (0.0, 0.0, 0.0)), (0.365079, (0.319444, 0.319444, 0.444444)),
                      (0.746032, (0.652778, 0.777778, 0.777778)), (1.0, (1.0, 1.0, 1.0)))),
    Colormap("ct", ((0.0, (0.0, 0.0, 0.0)), (0.3, (0.55, 0.25, 0.15)), (0.5, (0.88, 0.60, 0.29)),
                    (0.75, (1.0, 0.94, 0.85)), (1.0, (1.0, 1.0, 1.0)))),
    # Hue sweep blue → cyan → green → yellow → red, for iso-shell pictures where distinct hues matter more
    # than perceptual order.
    Colormap("rainbow", _even("0000ff", "00ffff", "00ff00", "ffff00", "ff0000")),
)

#: name → colormap, in a stable order (the order ``server.hello`` may list them in).
COLORMAPS: dict[str, Colormap] = {m.name: m for m in _MAPS}


def colormap(name: str) -> Colormap:
    """The colormap called ``name``.

    Raises:
        KeyError: unknown name (the message lists the known ones).
    """
    try:
        return COLORMAPS[name]
    except KeyError:
        raise KeyError(f"unknown colormap {name!r}; expected one of {list(COLORMAPS)}") from None
