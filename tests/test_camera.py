"""Camera math: ray generation, framing, orbit, validation."""

from __future__ import annotations

import numpy as np
import pytest

from volserve.render.camera import Camera, CameraError, framing_camera


def test_perspective_centre_ray_points_at_target():
    c = Camera(position=(0, 0, 5), target=(0, 0, 0), fov=40)
    o, d = c.rays(3, 3, np.array([[1, 1]]))
    np.testing.assert_allclose(o[0], [0, 0, 5])
    np.testing.assert_allclose(d[0], [0, 0, -1], atol=1e-12)


def test_perspective_corner_ray_angle_is_half_fov():
    c = Camera(position=(0, 0, 5), target=(0, 0, 0), fov=60)
    h = 1000
    _, d = c.rays(h, h, np.array([[h // 2, 0]]))  # top-centre pixel
    angle = np.degrees(np.arccos(-d[0, 2]))
    assert angle == pytest.approx(30.0, abs=0.1)
    assert d[0, 1] > 0, "row 0 is the top of the image"


def test_orthographic_rays_are_parallel_and_span_height():
    c = Camera(position=(0, 0, 5), target=(0, 0, 0), projection="orthographic", height=4.0)
    o, d = c.rays(4, 2)
    np.testing.assert_allclose(d, np.tile([0, 0, -1.0], (8, 1)), atol=1e-12)
    assert o[:, 1].max() - o[:, 1].min() == pytest.approx(2.0)   # pixel centres: 4 * (1 - 1/2)
    assert o[:, 0].max() - o[:, 0].min() == pytest.approx(6.0)   # aspect 2: width 8, centres 8 * 3/4


def test_orbit_keeps_distance_and_framing_fits_box():
    c = framing_camera(np.array([10.0, 20.0, 30.0]))
    dist = np.linalg.norm(c.position)
    radius = 0.5 * np.linalg.norm([10, 20, 30])
    assert dist * np.sin(np.radians(c.fov / 2)) >= radius
    o = c.orbit(90, 20)
    assert np.linalg.norm(o.position) == pytest.approx(dist)


@pytest.mark.parametrize("kw,path", [({"position": (0, 0, 0)}, "/target"), ({"up": (0, 0, 1)}, "/up"),
                                     ({"fov": 0}, "/fov"), ({"projection": "fisheye"}, "/projection"),
                                     ({"position": (float("nan"), 0, 1)}, "/position")])
def test_bad_cameras(kw, path):
    with pytest.raises(CameraError) as e:
        Camera(**{"position": (0, 0, 5), **kw})
    assert e.value.path == path


def test_json_round_trip():
    c = Camera(position=(1, 2, 3), target=(0, 1, 0), up=(0, 0, 1), projection="orthographic", height=3)
    assert Camera.from_json(c.to_json()) == c
    with pytest.raises(CameraError):
        Camera.from_json({"zoom": 2})
