"""``volserve render`` renders every shared dataset and every synthetic one to a non-empty image."""

from __future__ import annotations

import numpy as np
import pytest

from conftest import DATASETS
from volserve.cli import main
from volserve.render.encode import decode_image
from volserve.volume.synthetic import SYNTHETIC

SHARED = ["nucleon.nhdr", "neghip.nrrd", "hydrogenatom.nhdr", "engine.nrrd", "aneurism.vti", "tooth.nrrd",
          "cthead.nrrd", "walnut.nhdr", "stent.npy", "carotid.nrrd", "mr-series"]


def _check(path):
    img = decode_image(path.read_bytes())
    alpha = img[..., 3]
    # Something is drawn, and not a uniform slab: the default TF shows structure.
    assert alpha.max() > 0.1, "image is empty"
    assert (alpha > 0.02).mean() < 0.95 and img[..., :3].std() > 0.01


@pytest.mark.parametrize("name", SHARED)
def test_render_every_shared_dataset(datasets_dir, tmp_path, name, capsys):
    out = tmp_path / "out.png"
    assert main(["render", str(datasets_dir / name), "-o", str(out), "--size", "64x64", "--shading"]) == 0
    assert "64x64" in capsys.readouterr().out
    _check(out)


@pytest.mark.parametrize("kind", sorted(SYNTHETIC))
def test_render_every_synthetic_kind(tmp_path, kind):
    out = tmp_path / "out.png"
    assert main(["render", f"synthetic:{kind}", "-o", str(out), "--size", "48x48"]) == 0
    _check(out)


def test_render_options_reach_the_renderer(tmp_path):
    a, b = tmp_path / "ext.exr", tmp_path / "mip.exr"
    main(["render", "synthetic:marschner_lobb", "-o", str(a), "--size", "32x32"])
    main(["render", "synthetic:marschner_lobb", "-o", str(b), "--size", "32x32", "--tf", "mip-grayscale"])
    ia, ib = decode_image(a.read_bytes()), decode_image(b.read_bytes())
    assert ia.shape == ib.shape == (32, 32, 4)
    assert np.abs(ia - ib).max() > 0.05
