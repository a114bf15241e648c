"""volume.probe: the value under the cursor in data units (volume/probe.py, net/handlers/volumes.py).

Oracle: the voxels at their centres, exact trilinear interpolation between them written out by
hand, and the model's map from voxel index to patient position.
"""

from __future__ import annotations

import asyncio

import numpy as np
import pytest

from gateway_helpers import make_data_dir
from session_helpers import open_session

from volserve.net.errors import InvalidParams, UnknownId
from volserve.volume import Volume
from volserve.volume.formats.orientation import axes_direction
from volserve.volume.probe import probe

DATA = np.arange(5 * 6 * 7, dtype=np.int16).reshape(5, 6, 7) * 3 - 100   # (Z, Y, X)


def oriented() -> Volume:
    return Volume(DATA, spacing=(0.5, 1.5, 2.0), direction=tuple(map(tuple, axes_direction("RPI"))),
                  origin=(10.0, 20.0, 30.0))


def world_of(vol: Volume, ijk) -> np.ndarray:
    """World (LPS centred) position of continuous voxel index (i, j, k)."""
    q = (np.asarray(ijk, dtype=np.float64) - (np.asarray(vol.dims) - 1) / 2) * np.asarray(vol.spacing)
    return np.asarray(vol.direction) @ q


def test_voxel_centres_between_and_outside() -> None:
    vol = oriented()
    pts = [world_of(vol, (2, 3, 1)), world_of(vol, (2.25, 3.5, 1.75)), world_of(vol, (7.5, 0, 0))]
    got = probe(vol, pts)
    assert got["values"][0] == DATA[1, 3, 2]
    # Trilinear by hand: weights of the 8 neighbours of (2.25, 3.5, 1.75).
    fx, fy, fz = 0.25, 0.5, 0.75
    expect = sum(DATA[1 + dz, 3 + dy, 2 + dx] * (fx if dx else 1 - fx) * (fy if dy else 1 - fy) * (fz if dz else 1 - fz)
                 for dx in (0, 1) for dy in (0, 1) for dz in (0, 1))
    assert got["values"][1] == pytest.approx(expect, abs=1e-9)
    assert got["values"][2] is None
    np.testing.assert_allclose(got["voxels"][1], (2.25, 3.5, 1.75), atol=1e-12)
    # Patient position: origin + direction @ (spacing * ijk).
    np.testing.assert_allclose(got["patient"][0], np.asarray(vol.origin) + np.asarray(vol.direction) @ (
        np.asarray(vol.spacing) * (2, 3, 1)), atol=1e-12)
    near = probe(vol, [world_of(vol, (2.4, 3.6, 0.6))], "nearest")
    assert near["values"] == [float(DATA[1, 4, 2])]


def run(tmp_path, fn):
    make_data_dir(tmp_path)

    async def main():
        async with open_session(tmp_path / "data", tmp_path / "state") as s:
            return await fn(s)
    return asyncio.run(main())


def test_the_method_reads_the_open_volume_and_refuses_bad_params(tmp_path) -> None:
    async def go(s):
        opened = await s.call("volume.open", {"path": "tiny.npy"})   # (4, 5, 6) u1, values 0..119 in C order
        vid = opened["id"]
        centre = await s.call("volume.probe", {"id": vid, "points": [[0, 0, 0], [100, 0, 0]]})
        corner = await s.call("volume.probe", {"id": vid, "points": [[-2.5, -2.0, -1.5]], "interpolation": "nearest"})
        errors = []
        for params in ({"id": "v-nope", "points": [[0, 0, 0]]}, {"id": vid, "points": [[0, 0]]},
                       {"id": vid, "points": []}, {"id": vid, "points": [[0, 0, 0]], "interpolation": "cubic"}):
            try:
                await s.call("volume.probe", params)
            except (UnknownId, InvalidParams) as e:
                errors.append((e.code, e.data.get("path")))
        return centre, corner, errors
    centre, corner, errors = run(tmp_path, go)
    # The centre is voxel (2.5, 2, 1.5); the ramp v = 30 k + 6 j + i is linear, so trilinear is exact.
    assert centre["values"][0] == pytest.approx(30 * 1.5 + 6 * 2 + 2.5, abs=1e-9)
    assert centre["values"][1] is None
    assert corner["values"] == [0.0] and corner["voxels"][0] == [0.0, 0.0, 0.0]
    assert errors[0] == (-32001, "/params/id")
    assert [code for code, _ in errors[1:]] == [-32602, -32602, -32602]
    assert errors[1][1].startswith("/params/points") and errors[3][1] == "/params/interpolation"
