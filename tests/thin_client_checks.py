"""Run *inside* the thin virtual environment by tests/test_thin_client.py (not collected by pytest).

    python -I thin_client_checks.py URL TOKEN OUT_DIR base|images

Only ``volserve-client`` (``pip install ./client``; ``images``: with ``[images]``) is installed
there. The script checks what needs that environment, prints one JSON object on stdout and
writes the pixels it received to OUT_DIR for the test to compare with the full stack.
Assertions here fail the script (exit code 1, the traceback on stderr).
"""

from __future__ import annotations

import asyncio
import importlib.util
import json
import sys
from pathlib import Path

#: What the thin client must not need (nor have): the server's GL/CL/imaging stack and jsonschema.
SERVER_STACK = ("moderngl", "pyopencl", "OpenImageIO", "jsonschema", "volserve")
SCENE = {"render": {"jitter": False}}
W, H = 48, 32


def absent(names: tuple[str, ...]) -> dict[str, bool]:
    return {n: importlib.util.find_spec(n) is None for n in names}


async def base(url: str, token: str, out: Path) -> dict:
    from volserve_client import AsyncClient, Frame, InvalidParams, UnknownId
    import volserve_proto.errors

    report: dict = {"absent": absent(SERVER_STACK + ("PIL",))}
    async with AsyncClient.connect(url, token=token) as c:
        report["validate"] = c.validate
        hello = await c.hello("thin-client-test")
        report["protocol"] = hello.protocol
        report["renderers"] = [r.name for r in hello.renderers]
        vol = await c.open_volume(synthetic={"kind": "sphere", "size": 32})
        scene = await c.create_scene(vol, **SCENE)
        raw = await c.render(scene, W, H, format="raw")
        assert isinstance(raw, Frame) and raw.format == "raw" and raw.result["bytes"] == len(raw.data)
        img = raw.array()
        assert img.shape == (H, W, 4) and img.dtype.name == "float32", img.shape
        (out / "raw.f4").write_bytes(raw.data)
        png = await c.render(scene, W, H, format="png")
        assert png.data[:8] == b"\x89PNG\r\n\x1a\n" and png.width == W
        try:
            png.array()
        except RuntimeError as e:      # no Pillow here: a clear error, not an ImportError from deep inside
            report["png_without_pillow"] = str(e)

        # No local validation: the server's InvalidParams, raised as the shared class, with its path.
        try:
            await c.update_scene(scene, camera={"fov": 0})
        except InvalidParams as e:
            assert type(e) is volserve_proto.errors.InvalidParams
            report["invalid_path"] = e.path

        sub = await c.subscribe(scene, 32, 32, format="raw")
        first = await sub.next(timeout=60)
        moved = await c.update_scene(scene, camera={"fov": 20})
        f = await sub.next(timeout=60)
        while (f.version or 0) < moved.version:
            f = await sub.next(timeout=60)
        report["stream"] = {"first_version": first.version, "update_version": moved.version,
                            "last_version": f.version, "subscription": f.subscription == sub.id,
                            "changed": first.data != f.data, "shape": list(f.array().shape)}
        await sub.close()
        try:
            await c.ack(sub.id, f.seq, wait=True)
        except UnknownId:
            report["stream"]["closed"] = True

    from volserve_client import Client   # the blocking wrapper, on its own loop thread
    with Client(url, token=token) as sc:
        v = sc.open_volume(synthetic={"kind": "sphere", "size": 16})
        report["sync_shape"] = list(sc.render(sc.create_scene(v), 8, 6).array().shape)
    report["modules"] = sorted(m for m in SERVER_STACK if m in sys.modules)
    return report


async def images(url: str, token: str, out: Path) -> dict:
    from volserve_client import AsyncClient
    import numpy as np

    report: dict = {"absent": absent(SERVER_STACK), "pillow": importlib.util.find_spec("PIL") is not None}
    async with AsyncClient.connect(url, token=token) as c:
        vol = await c.open_volume(synthetic={"kind": "sphere", "size": 32})
        scene = await c.create_scene(vol, **SCENE)
        for fmt in ("png", "jpeg"):
            frame = await c.render(scene, W, H, format=fmt, quality=95)
            px = frame.array()
            (out / f"{fmt}.bin").write_bytes(frame.data)
            np.save(out / f"{fmt}.npy", px)
            report[fmt] = list(px.shape)
    return report


def main() -> int:
    url, token, out, mode = sys.argv[1:5]
    out_dir = Path(out)
    out_dir.mkdir(parents=True, exist_ok=True)
    report = asyncio.run(asyncio.wait_for({"base": base, "images": images}[mode](url, token, out_dir), 240))
    print(json.dumps(report))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
