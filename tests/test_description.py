"""volume/description.py and the engine's describe op: numbers equal the numpy oracle; renders reuse the load."""

from __future__ import annotations

import numpy as np
import pytest

from volserve.tf.auto import auto_tf_from_histogram
from volserve.volume import Volume
from volserve.volume.description import describe_volume, histogram_counts, numpy_histogram_counts, read_errors
from volserve.volume import VolumeError


def test_describe_matches_the_numpy_oracle():
    rng = np.random.default_rng(3)
    vol = Volume((rng.normal(1000, 300, size=(20, 18, 16))).clip(0, 4095).astype(np.uint16), spacing=(1, 2, 0.5))
    d = describe_volume(vol)                                  # OpenCL histogram
    oracle = numpy_histogram_counts(vol)
    assert d["info"]["histogram"]["bins"] == oracle.tolist() == histogram_counts(vol).tolist()
    assert d["info"]["value_range"] == list(vol.value_range) and d["info"]["dims"] == [16, 18, 20]
    assert d["extent"] == [15.0, 34.0, 9.5] and d["nbytes"] == vol.nbytes
    assert d["default_tf"] == auto_tf_from_histogram(oracle, vol.value_range)
    assert d["info"]["histogram"]["log"][int(np.argmax(oracle))] == pytest.approx(np.log10(1 + oracle.max()), abs=1e-5)


@pytest.mark.parametrize("dtype,lo,hi", [(np.uint8, 0, 255), (np.uint16, 0, 65535), (np.int16, -32768, 32767),
                                         (np.uint16, 65000, 65003), (np.int16, -1024, 3071), (np.uint8, 7, 7)])
def test_integer_histograms_by_level_equal_the_oracle(dtype, lo, hi):
    """The bincount-of-levels path (integer data) bins exactly as np.histogram, narrow, signed and
    constant ranges included (the value range's ends are the data's own min and max)."""
    from volserve.volume.description import level_histogram_counts
    rng = np.random.default_rng(7)
    vol = Volume(rng.integers(lo, hi + 1, size=(23, 17, 29)).astype(dtype))
    assert level_histogram_counts(vol).tolist() == numpy_histogram_counts(vol).tolist() == histogram_counts(vol).tolist()
    assert int(level_histogram_counts(vol).sum()) == vol.data.size


def test_os_errors_become_volume_errors():
    with pytest.raises(VolumeError, match="no such file"):
        with read_errors():
            open("/nonexistent/volume.raw")
    with pytest.raises(VolumeError, match="PermissionError"):
        with read_errors():
            raise PermissionError(13, "Permission denied", "/data/x.nrrd")


def test_engine_describe_then_render_reads_the_file_once(datasets_dir):
    from volserve.render.engine import Engine
    from volserve.render.scene import Scene
    eng = Engine()
    ref = {"key": "file:nucleon", "spec": {"path": str(datasets_dir / "nucleon.nhdr")}}
    d = eng.describe(ref)
    assert d["info"]["dims"] == [41, 41, 41] and len(d["info"]["histogram"]["bins"]) == 256
    parts = Scene.from_json({"tf": d["default_tf"]}).to_json()
    versions = {"camera": 910001, "tf": 910002, "lights": 910003, "render": 910004, "light": {"l1": 910003}}
    header, _ = eng.render({"scene_id": "s", "volume": ref, "scene": parts, "versions": versions,
                            "width": 16, "height": 16, "format": "raw"})
    assert header["width"] == 16
    assert eng.volumes.loads == 1, "describe's load serves the renders that follow"
    eng.drop_volume("file:nucleon")
    assert "file:nucleon" not in eng.volumes
