"""End to end: the gateway process never reads voxels nor loads OpenCL/GL; the worker describes volumes.

Runs against the real server subprocess of test_e2e.py (EGL worker on llvmpipe, PoCL) and looks at
the gateway from outside, through /proc: the libraries mapped into it and the bytes it read.
"""

from __future__ import annotations

import asyncio
import json
import urllib.request

import pytest

from conftest import DATASETS
from test_e2e import TOKEN, server  # noqa: F401 - the module-scoped server fixture

pytestmark = pytest.mark.e2e

#: Libraries that would mean voxel work (OpenCL) or GL in the gateway. (OpenImageIO may be there:
#: volume.list counts the pages of multi-page TIFFs, a header read.)
HEAVY = ("pyopencl", "libOpenCL", "libpocl", "moderngl", "glcontext", "libEGL")


def _worker_pid(port: int) -> int:
    with urllib.request.urlopen(f"http://127.0.0.1:{port}/healthz?token={TOKEN}", timeout=5) as r:
        return int(json.loads(r.read())["worker"]["pid"])


def _parent(pid: int) -> int:
    with open(f"/proc/{pid}/stat") as fh:
        return int(fh.read().rsplit(")", 1)[1].split()[1])


def _mapped_libraries(pid: int) -> set[str]:
    with open(f"/proc/{pid}/maps") as fh:
        return {line.split()[-1] for line in fh if "/" in line}


def _bytes_read(pid: int) -> int:
    """rchar: every byte the process read through read(2) and friends (files and sockets)."""
    with open(f"/proc/{pid}/io") as fh:
        return int(next(line for line in fh if line.startswith("rchar:")).split()[1])


def test_volume_open_reads_no_voxels_in_the_gateway(server):  # noqa: F811
    from volserve_client import AsyncClient
    url, port = server
    worker = _worker_pid(port)
    gateway = _parent(worker)

    async def go():
        async with await AsyncClient.connect(url, token=TOKEN) as c:
            await c.hello()
            opened = {}
            for name in ("aneurism.vti", "stent.npy", "cthead.nrrd"):
                before = _bytes_read(gateway)
                vol = await c.open_volume(path=name)
                opened[name] = (_bytes_read(gateway) - before, vol.info)
                scene = await c.create_scene(vol)
                frame = await c.render(scene, 32, 32, format="raw")
                assert frame.array()[..., 3].max() > 0.05, name     # the worker kept what it described
            return opened
    opened = asyncio.run(asyncio.wait_for(go(), 120))
    for name, (read, info) in opened.items():
        size = (DATASETS / name).stat().st_size
        # The request and reply cross the socket (a few KiB with the histogram); the file is never read.
        assert read < 64 * 1024 < size, (name, read, size)
        assert info.bytes > size / 4 and len(info.histogram.bins) == 256
    libs = _mapped_libraries(gateway)
    assert not [lib for lib in libs if any(h in lib for h in HEAVY)], sorted(libs)
    # Positive control: the worker is where OpenCL (the histogram) and EGL live.
    worker_libs = _mapped_libraries(_worker_pid(port))
    assert any("libOpenCL" in lib or "pyopencl" in lib for lib in worker_libs)
    assert any("libEGL" in lib for lib in worker_libs)
