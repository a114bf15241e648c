"""GLSL sources from ``shaders/``: includes, declared defines, and a compiled-program cache.

A shader declares the defines it understands in a ``// @defines: A B C`` line; asking for
an undeclared define is an error (a typo would otherwise silently compile the wrong
variant). Defines are compile-time and part of the program's cache key; uniforms are
per frame and never recompile.
"""

from __future__ import annotations

import re
from functools import lru_cache
from pathlib import Path

SHADER_DIR = Path(__file__).resolve().parents[3] / "shaders"
_INCLUDE = re.compile(r'^\s*#include\s+"([^"]+)"\s*$', re.M)
_DECLARED = re.compile(r"^//\s*@defines:(.*)$", re.M)


class ShaderError(RuntimeError):
    pass


@lru_cache(maxsize=None)
def _read(name: str) -> str:
    path = SHADER_DIR / name
    if not path.is_file():
        raise ShaderError(f"shader source {name!r} not found in {SHADER_DIR}")
    return path.read_text()


def declared_defines(name: str) -> set[str]:
    """Defines a shader (and its includes) declares with ``// @defines:``."""
    out: set[str] = set()
    for line in _DECLARED.findall(expand(name)):
        out.update(line.split())
    return out


def expand(name: str, _stack: tuple[str, ...] = ()) -> str:
    """The source with ``#include "x.glsl"`` replaced recursively (cycles are an error)."""
    if name in _stack:
        raise ShaderError(f"include cycle: {' -> '.join(_stack + (name,))}")
    src = _read(name)
    return _INCLUDE.sub(lambda m: expand(m.group(1), _stack + (name,)), src)


def source(name: str, defines: dict[str, object] | None = None) -> str:
    """Full GLSL for ``name`` with ``#define``s inserted after ``#version``."""
    defines = defines or {}
    unknown = set(defines) - declared_defines(name)
    if unknown:
        raise ShaderError(f"{name}: undeclared define(s) {sorted(unknown)}")
    body = expand(name)
    m = re.search(r"^#version[^\n]*\n", body, re.M)
    if m is None:
        raise ShaderError(f"{name}: no #version line")
    defs = "".join(f"#define {k} {'' if v is True else v}\n" for k, v in sorted(defines.items()))
    # GLSL allows only comments before #version, so the defines go right after it.
    return body[: m.end()] + defs + body[m.end():]
