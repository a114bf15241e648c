"""The process's GL context holder: one headless EGL context per process, owned by one thread."""

from __future__ import annotations

import os
import threading

import moderngl

_ctx: moderngl.Context | None = None
_owner: int | None = None
_lock = threading.Lock()


def gl_context() -> moderngl.Context:
    """The process-wide EGL context, created on first use.

    ``VOLSERVE_EGL_DEVICE`` picks the EGL device index on multi-GPU machines. The context
    may only be used from the thread that created it (DESIGN.md: GL contexts are owned
    by one thread of one process).
    """
    global _ctx, _owner
    with _lock:
        if _ctx is None:
            kwargs = {}
            if "VOLSERVE_EGL_DEVICE" in os.environ:
                kwargs["device_index"] = int(os.environ["VOLSERVE_EGL_DEVICE"])
            _ctx = moderngl.create_standalone_context(backend="egl", require=430, **kwargs)
            _owner = threading.get_ident()
        elif _owner != threading.get_ident():
            raise RuntimeError("the GL context belongs to another thread")
        return _ctx


def gl_info() -> dict:
    info = gl_context().info
    return {"renderer": info["GL_RENDERER"], "vendor": info["GL_VENDOR"], "version": info["GL_VERSION"]}
