"""Frame encoders: round trips per format against the documented colour/alpha conventions."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from volserve.render.encode import (
    EncodeError,
    decode_image,
    encode_frame,
    linear_to_srgb,
    srgb_to_linear,
    write_image,
)

H, W = 48, 64


def frame(seed: int = 0) -> np.ndarray:
    """A premultiplied linear RGBA frame with smooth colour, varying alpha and a transparent corner."""
    rng = np.random.default_rng(seed)
    y, x = np.mgrid[0:H, 0:W]
    straight = np.stack([x / (W - 1), y / (H - 1), rng.random((H, W))], axis=-1)
    alpha = np.clip(0.2 + 0.8 * (x + y) / (W + H - 2), 0, 1)
    alpha[:5, :5] = 0.0
    rgba = np.concatenate([straight * alpha[..., None], alpha[..., None]], axis=-1)
    return rgba.astype(np.float32)


def test_srgb_curve() -> None:
    x = np.linspace(0, 1, 1001)
    np.testing.assert_allclose(srgb_to_linear(linear_to_srgb(x)), x, atol=1e-12)
    assert linear_to_srgb(np.array([0.0, 1.0, 0.0031308])) == pytest.approx([0.0, 1.0, 0.04045], abs=1e-5)
    assert float(linear_to_srgb(np.array(0.5))) == pytest.approx(0.7353569830524495, abs=1e-12)


def test_raw_is_exact() -> None:
    rgba = frame()
    data = encode_frame(rgba, "raw")
    assert data == rgba.astype("<f4").tobytes()
    np.testing.assert_array_equal(decode_image(data, shape=(H, W)), rgba)


def test_png_straight_alpha_srgb_round_trip() -> None:
    rgba = frame()
    data = encode_frame(rgba, "png")
    assert data[:8] == b"\x89PNG\r\n\x1a\n"
    back = decode_image(data)
    assert back.shape == (H, W, 4)
    alpha = rgba[..., 3:]
    straight = np.where(alpha > 0, rgba[..., :3] / np.where(alpha > 0, alpha, 1), 0)
    # 8-bit quantisation is half a step; the encoder's 16-bit linear lookup table adds at most
    # 0.05 of a step (12.92 · 255 / 65535 at the steep foot of the curve).
    assert np.abs(back[..., :3] - linear_to_srgb(straight)).max() <= 0.55 / 255
    assert np.abs(back[..., 3:] - alpha).max() <= 0.5 / 255 + 1e-6
    assert np.all(back[:5, :5] == 0.0)  # fully transparent pixels store black
    # Re-premultiplying in linear light recovers the frame to within an 8-bit sRGB step.
    recovered = srgb_to_linear(back[..., :3]) * back[..., 3:]
    assert np.abs(recovered - rgba[..., :3]).max() < 1.5 / 255


def test_png_rows_are_top_to_bottom() -> None:
    rgba = np.zeros((H, W, 4), np.float32)
    rgba[0, :, 0] = 1.0  # red top row
    rgba[..., 3] = 1.0
    back = decode_image(encode_frame(rgba, "png"))
    assert back[0, 0, 0] == 1.0 and back[-1, 0, 0] == 0.0


def test_exr_round_trip_half_precision() -> None:
    rgba = frame()
    rgba[0, 0] = [2.5, 0.001, 7.0, 1.0]  # values outside [0, 1] survive: EXR is the float reference
    data = encode_frame(rgba, "exr")
    assert data[:4] == b"\x76\x2f\x31\x01"
    back = decode_image(data)
    assert back.shape == (H, W, 4) and back.dtype == np.float32
    np.testing.assert_allclose(back, rgba.astype(np.float16).astype(np.float32), rtol=0, atol=0)
    np.testing.assert_allclose(back, rgba, rtol=2**-10, atol=2**-24)


def test_jpeg_decodes_to_size_and_colour() -> None:
    rgba = np.zeros((H, W, 4), np.float32)
    rgba[..., :3] = [0.2, 0.5, 0.05]
    rgba[..., 3] = 1.0
    data = encode_frame(rgba, "jpeg", quality=95)
    assert data[:2] == b"\xff\xd8"
    back = decode_image(data)
    assert back.shape == (H, W, 3)
    # Flat colour: JPEG is nearly exact; the stored values are sRGB.
    np.testing.assert_allclose(back.mean(axis=(0, 1)), linear_to_srgb(np.array([0.2, 0.5, 0.05])), atol=2 / 255)


def test_jpeg_composites_over_background() -> None:
    rgba = np.zeros((H, W, 4), np.float32)  # fully transparent
    black = decode_image(encode_frame(rgba, "jpeg"))
    assert black.max() <= 1 / 255
    grey = decode_image(encode_frame(rgba, "jpeg", background=(0.5, 0.5, 0.5)))
    np.testing.assert_allclose(grey.mean(), linear_to_srgb(np.array(0.5)), atol=1 / 255)
    # Half-covered white over black: premultiplied rgb 0.5 → linear 0.5.
    rgba[...] = [0.5, 0.5, 0.5, 0.5]
    half = decode_image(encode_frame(rgba, "jpeg"))
    np.testing.assert_allclose(half.mean(), linear_to_srgb(np.array(0.5)), atol=1 / 255)


def test_jpeg_quality_changes_size() -> None:
    rgba = frame()
    assert len(encode_frame(rgba, "jpeg", quality=30)) < len(encode_frame(rgba, "jpeg", quality=95))


def test_nan_and_out_of_range_are_clamped() -> None:
    rgba = frame()
    rgba[1, 1] = [np.nan, 5.0, -1.0, 1.0]
    back = decode_image(encode_frame(rgba, "png"))
    assert back[1, 1].tolist() == [0.0, 1.0, 0.0, 1.0]


def test_write_image_picks_format_from_extension(tmp_path: Path) -> None:
    rgba = frame()
    for name, magic in [("shot.png", b"\x89PNG"), ("ref.exr", b"\x76\x2f\x31\x01"), ("thumb.jpg", b"\xff\xd8")]:
        path = write_image(tmp_path / name, rgba)
        assert path.read_bytes().startswith(magic)
        assert decode_image(path.read_bytes()).shape[:2] == (H, W)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["ref.exr", "shot.png", "thumb.jpg"]  # no temp files
    with pytest.raises(EncodeError, match="bmp"):
        write_image(tmp_path / "x.bmp", rgba)


@pytest.mark.parametrize("bad", [np.zeros((4, 4, 3), np.float32), np.zeros((4, 4), np.float32),
                                 np.zeros((4, 4, 4), np.uint8)])
def test_bad_frames(bad: np.ndarray) -> None:
    with pytest.raises(EncodeError):
        encode_frame(bad, "png")


def test_bad_format_and_bytes() -> None:
    with pytest.raises(EncodeError, match="gif"):
        encode_frame(frame(), "gif")
    with pytest.raises(EncodeError, match="quality"):
        encode_frame(frame(), "jpeg", quality=0)
    with pytest.raises(EncodeError):
        decode_image(b"definitely not an image")
    with pytest.raises(EncodeError):
        decode_image(b"\0" * 10, shape=(H, W))
