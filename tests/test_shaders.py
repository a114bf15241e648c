"""Shader sources: includes, declared defines, first-line contract, every variant compiles."""

from __future__ import annotations

import itertools

import pytest

from volserve.render.shaders import SHADER_DIR, ShaderError, declared_defines, expand, source


def test_every_shader_starts_with_what_it_computes():
    files = [p for p in SHADER_DIR.rglob("*") if p.suffix in (".frag", ".vert", ".glsl", ".comp")]
    assert len(files) >= 4
    for p in files:
        first = p.read_text().splitlines()[0]
        assert first.startswith("//") and len(first) > 20, f"{p.name}: first line must say what it computes"
    assert "Eq. 2.28" in (SHADER_DIR / "raycast.frag").read_text().splitlines()[0]


def test_includes_expand_and_undeclared_defines_fail():
    src = expand("raycast.frag")
    assert "#include" not in src and "pcg_hash" in src
    assert {"SHADING", "SKIP_EMPTY", "COMPOSITING_EXTINCTION"} <= declared_defines("raycast.frag")
    with pytest.raises(ShaderError, match="undeclared"):
        source("raycast.frag", {"SHADNG": True})
    with pytest.raises(ShaderError, match="not found"):
        source("no_such_shader.frag")
    out = source("raycast.frag", {"SHADING": True, "N_CLIP_PLANES": 2})
    lines = out.splitlines()
    v = next(i for i, line in enumerate(lines) if line.startswith("#version"))
    assert lines[v + 1:v + 3] == ["#define N_CLIP_PLANES 2", "#define SHADING "]


def test_all_raycast_variants_compile(renderer):
    """Every combination the planner can ask for links on this GL."""
    ctx = renderer.ctx
    vert = source("fullscreen.vert")
    n = 0
    for comp in ("EXTINCTION", "ALPHA_CORRECTED", "ALPHA_FIRST_ORDER", "MIP", "MINIP", "AVERAGE"):
        extras = [{}] if comp in ("MIP", "MINIP", "AVERAGE") else [
            dict(x) for x in itertools.chain.from_iterable(
                itertools.combinations([("SHADING", True), ("SKIP_EMPTY", True)], r) for r in range(3))]
        extras += [{"SHADING": True, "GRADIENT_PRECOMPUTED": True, "N_LIGHTS": 3},
                   {"SHADING": True, "N_LIGHTS": 1}] if comp in ("EXTINCTION", "ALPHA_CORRECTED", "ALPHA_FIRST_ORDER") else []
        for extra in extras:
            for planes in (0, 3):
                defs = {f"COMPOSITING_{comp}": True, **extra}
                if planes:
                    defs["N_CLIP_PLANES"] = planes
                ctx.program(vertex_shader=vert, fragment_shader=source("raycast.frag", defs)).release()
                n += 1
    ctx.program(vertex_shader=vert, fragment_shader=source("raycast.frag", {"FLOOR": True})).release()
    assert n >= 20


def test_all_slicing_variants_compile(renderer):
    ctx = renderer.ctx
    vert = source("slicing.vert")
    n = 0
    for comp in ("EXTINCTION", "ALPHA_CORRECTED", "ALPHA_FIRST_ORDER"):
        for extra in ({}, {"SKIP_EMPTY": True}, {"SHADING": True, "N_LIGHTS": 2},
                      {"SHADING": True, "GRADIENT_PRECOMPUTED": True, "SKIP_EMPTY": True, "N_LIGHTS": 0}):
            for planes in (0, 2):
                defs = {f"COMPOSITING_{comp}": True, **extra, **({"N_CLIP_PLANES": planes} if planes else {})}
                ctx.program(vertex_shader=vert, fragment_shader=source("slicing.frag", defs)).release()
                n += 1
    ctx.program(vertex_shader=source("fullscreen.vert"), fragment_shader=source("background.frag")).release()
    assert n == 24
    assert "Eq. 2.28" in (SHADER_DIR / "slicing.frag").read_text().splitlines()[0]
