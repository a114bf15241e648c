"""Frame read-back: from the float target to the bytes an encoder takes, in one GL pass and one read.

The compositing passes leave a linear, premultiplied float RGBA frame in the target (16 bytes
a pixel). Reading that back and converting it on the CPU cost ~15 ms for a 1024×821 frame on
this machine's CPU (the sRGB lookup over 2.5 M channels), more than the render itself on a
GPU. For JPEG and PNG the conversion runs as one more full-screen pass (``encode8.frag``)
into an RGBA8 target instead, which also flips the rows, so the read is 3 or 4 bytes a
pixel, top row first, straight into the frame's byte buffer at the band's offset (moderngl
``read_into``: no intermediate array, no flip copy). EXR and raw frames keep the float
read-back (they are the lossless formats; the CPU encoder does their work).

Reading can be limited to rows ``[y0, y1)`` of the image: the progressive stills
(render/stills.py) draw a frame band by band with a scissor and read each band as it is
done. Pixels are those of the whole frame (rays come from ``gl_FragCoord`` and the
frame size), so a still assembled from bands equals the one drawn at once.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Any, ClassVar

import numpy as np

from .nodes import ProgramVariant
from .resources import Node

#: Bytes per pixel of each format's read-back (JPEG: RGB, PNG: straight RGBA, EXR/raw: float RGBA).
PIXEL_BYTES = {"jpeg": 3, "png": 4, "exr": 16, "raw": 16}


@dataclass(frozen=True)
class FrameTarget8(Node):
    """An RGBA8 render target of one size: the display-encoded frame before it is read."""

    width: int
    height: int
    kind: ClassVar[str] = "frame_target8"

    def build(self, ctx: Any) -> "Target8":
        return Target8(ctx.gl, self.width, self.height)

    def nbytes(self, value: Any) -> int:
        return self.width * self.height * 4


class Target8:
    def __init__(self, gl: Any, width: int, height: int) -> None:
        self.color = gl.texture((width, height), 4, dtype="f1")
        self.fbo = gl.framebuffer(color_attachments=[self.color])

    def release(self) -> None:
        self.fbo.release()
        self.color.release()


def encode_program(fmt: str) -> ProgramVariant:
    """The display-encoding pass for ``fmt`` (PNG: straight alpha; JPEG: over the background)."""
    return ProgramVariant("fullscreen.vert", "encode8.frag", (("STRAIGHT_ALPHA", True),) if fmt == "png" else ())


@dataclass
class FrameBytes:
    """A frame's pixels as the encoder takes them: ``height`` rows of ``width`` pixels, ``fmt``'s layout.

    8-bit formats hold rows top to bottom; float formats hold GL's order (bottom to top),
    flipped by :meth:`array`'s view (EXR/raw encoders copy anyway).
    """

    fmt: str
    width: int
    height: int
    data: bytearray = field(init=False)
    #: seconds spent in the GPU work (passes) and in the read-back, summed over bands
    render_s: float = 0.0
    readback_s: float = 0.0

    def __post_init__(self) -> None:
        self.data = bytearray(self.width * self.height * PIXEL_BYTES[self.fmt])

    @property
    def row_bytes(self) -> int:
        return self.width * PIXEL_BYTES[self.fmt]

    def array(self) -> np.ndarray:
        """The pixels as (H, W, C) without a copy (uint8 sRGB) or as float RGBA rows top to bottom."""
        if self.fmt in ("jpeg", "png"):
            return np.frombuffer(self.data, dtype=np.uint8).reshape(self.height, self.width, PIXEL_BYTES[self.fmt])
        return np.frombuffer(self.data, dtype=np.float32).reshape(self.height, self.width, 4)[::-1]


class RowReader:
    """The ``read`` callback of :meth:`Renderer.run`: finishes the passes, then reads rows into a :class:`FrameBytes`.

    Args:
        renderer: the frame loop (its GL context and resource cache).
        fmt: the frame format (what the rows are converted to).
        rows: image rows ``[y0, y1)``, top to bottom (None: all).
        out: the frame's bytes (a progressive still's buffer); None: one is made at the plan's size.
        background: linear RGB JPEG frames are composited over.
    """

    def __init__(self, renderer: Any, fmt: str, rows: tuple[int, int] | None = None, out: FrameBytes | None = None,
                 background: tuple[float, float, float] = (0.0, 0.0, 0.0)) -> None:
        self.renderer = renderer
        self.fmt = fmt
        self.rows = rows
        self.out = out
        self.background = background
        self.started = time.perf_counter()   # made right before the frame: plan, uploads, passes count as render

    def __call__(self, target: Any, sources: Any, plan: Any) -> FrameBytes:
        import moderngl
        r = self.renderer
        if self.out is None:
            self.out = FrameBytes(self.fmt, plan.width, plan.height)
        out = self.out
        if (out.width, out.height) != (plan.width, plan.height):
            raise ValueError(f"frame buffer {out.width}x{out.height} does not match the plan's {plan.width}x{plan.height}")
        y0, y1 = self.rows or (0, out.height)
        n = y1 - y0
        r.ctx.finish()               # the passes' time is render time, not read-back time
        t1 = time.perf_counter()
        if out.fmt in ("jpeg", "png"):
            t8 = r.cache.get(FrameTarget8(out.width, out.height), sources)
            prog = r.cache.get(encode_program(out.fmt), sources)
            t8.fbo.scissor = (0, y0, out.width, n)   # this pass writes image row y at GL row y
            t8.fbo.use()
            t8.fbo.viewport = (0, 0, out.width, out.height)
            r.ctx.disable(moderngl.BLEND)
            target.color.use(location=0)
            program = prog.program
            program["u_frame"].value = 0
            program["u_height"].value = out.height
            if "u_bg" in program:
                program["u_bg"].value = tuple(float(c) for c in self.background)
            prog.vao.render(moderngl.TRIANGLES, vertices=3)
            t8.fbo.read_into(out.data, viewport=(0, y0, out.width, n), components=PIXEL_BYTES[out.fmt],
                             alignment=1, dtype="f1", write_offset=y0 * out.row_bytes)
            t8.fbo.scissor = None
        else:
            gl_y0 = out.height - y1
            target.fbo.read_into(out.data, viewport=(0, gl_y0, out.width, n), components=4, alignment=1,
                                 dtype="f4", write_offset=gl_y0 * out.row_bytes)
        t2 = time.perf_counter()
        out.render_s += t1 - self.started
        out.readback_s += t2 - t1
        return out


__all__ = ["FrameBytes", "FrameTarget8", "PIXEL_BYTES", "RowReader", "Target8", "encode_program"]
