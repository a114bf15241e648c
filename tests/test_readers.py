"""Volume readers: round trips through every format, bad files, and the shared datasets."""

from __future__ import annotations

import base64
import os
import random
import zlib
from pathlib import Path

import nibabel
import nrrd
import numpy as np
import OpenImageIO as oiio
import pydicom
import pytest
from pydicom.dataset import Dataset, FileMetaDataset
from pydicom.uid import ExplicitVRLittleEndian, MRImageStorage, generate_uid

from volserve.volume import VolumeError
from volserve.volume.readers import list_datasets, open_volume, read_raw

# Distinct sizes per axis so a transposed or mirrored read cannot pass.
NZ, NY, NX = 6, 5, 4
SPACING = (0.5, 0.75, 2.0)


def sample(dtype: str = "u2") -> np.ndarray:
    """A (Z, Y, X) array whose every voxel is distinct and position-coded."""
    z, y, x = np.meshgrid(np.arange(NZ), np.arange(NY), np.arange(NX), indexing="ij")
    values = 100 * z + 10 * y + x
    if np.dtype(dtype).kind == "f":
        return (values * 0.25 - 3.0).astype(dtype)
    if np.dtype(dtype).kind == "i":
        return (values - 200).astype(dtype)
    return values.astype(dtype)


def assert_volume(vol, data: np.ndarray, spacing=SPACING, dtype: str | None = None) -> None:
    assert vol.data.shape == data.shape
    assert vol.data.dtype == np.dtype(dtype or data.dtype.str[1:])
    assert vol.data.dtype.isnative
    np.testing.assert_array_equal(vol.data, data)
    assert vol.spacing == pytest.approx(spacing, rel=0, abs=1e-6)


# ---------------------------------------------------------------- raw

@pytest.mark.parametrize("dtype", ["u1", "u2", "i2", "f4"])
@pytest.mark.parametrize("endian", ["little", "big"])
def test_raw_round_trip(tmp_path: Path, dtype: str, endian: str) -> None:
    data = sample(dtype)
    path = tmp_path / "vol.raw"
    data.astype(("<" if endian == "little" else ">") + dtype).tofile(path)
    vol = read_raw(path, dims=(NX, NY, NZ), dtype=dtype, endian=endian, spacing=SPACING)
    assert_volume(vol, data)
    assert vol.dims == (NX, NY, NZ)


def test_raw_offset_and_open_volume_options(tmp_path: Path) -> None:
    data = sample("u2")
    path = tmp_path / "vol.bin"
    path.write_bytes(b"HEADER!!" + data.astype(">u2").tobytes())
    vol = open_volume(path, dims=(NX, NY, NZ), dtype="uint16", endian="big", offset=8, spacing=SPACING)
    assert_volume(vol, data)


def test_raw_dims_from_file_name(tmp_path: Path) -> None:
    data = sample("u1")
    path = tmp_path / f"thing_{NX}x{NY}x{NZ}_uint8.raw"
    data.tofile(path)
    assert_volume(open_volume(path), data, spacing=(1, 1, 1))


def test_raw_wider_types_become_float(tmp_path: Path) -> None:
    data = sample("i4") * 1000
    path = tmp_path / "wide.raw"
    data.tofile(path)
    vol = read_raw(path, dims=(NX, NY, NZ), dtype="i4")
    assert vol.data.dtype == np.float32
    np.testing.assert_array_equal(vol.data, data.astype(np.float32))


# ---------------------------------------------------------------- NRRD

@pytest.mark.parametrize("encoding", ["raw", "gzip"])
@pytest.mark.parametrize("endian", ["little", "big"])
@pytest.mark.parametrize("dtype", ["u1", "i2", "f4"])
def test_nrrd_round_trip(tmp_path: Path, encoding: str, endian: str, dtype: str) -> None:
    data = sample(dtype)
    path = tmp_path / "vol.nrrd"
    header = {"encoding": encoding, "endian": endian, "space": "left-posterior-superior",
              "space directions": np.diag(SPACING)}
    nrrd.write(str(path), data.astype(("<" if endian == "little" else ">") + dtype), header, index_order="C")
    assert_volume(open_volume(path), data)


def test_nrrd_detached_header_with_spacings(tmp_path: Path) -> None:
    data = sample("u2")
    path = tmp_path / "vol.nhdr"
    nrrd.write(str(path), data, {"spacings": list(SPACING), "encoding": "raw"},
               detached_header=True, index_order="C")
    vol = open_volume(path)
    assert_volume(vol, data)
    # The raw file the header reads is listed once, through its header.
    assert [e["path"] for e in list_datasets(tmp_path)] == ["vol.nhdr"]
    # Opening the raw data file directly finds the header beside it.
    assert_volume(open_volume(tmp_path / "vol.raw"), data)


def test_nrrd_oblique_directions_keep_lengths(tmp_path: Path) -> None:
    data = sample("u1")
    c, s = np.cos(0.3), np.sin(0.3)
    dirs = np.array([[c * 0.5, s * 0.5, 0.0], [-s * 0.75, c * 0.75, 0.0], [0.0, 0.0, 2.0]])
    path = tmp_path / "oblique.nrrd"
    nrrd.write(str(path), data, {"space dimension": 3, "space directions": dirs}, index_order="C")
    assert_volume(open_volume(path), data)


# ---------------------------------------------------------------- NIfTI

@pytest.mark.parametrize("suffix", [".nii", ".nii.gz"])
@pytest.mark.parametrize("dtype", ["u1", "i2", "f4"])
def test_nifti_round_trip(tmp_path: Path, suffix: str, dtype: str) -> None:
    data = sample(dtype)
    img = nibabel.Nifti1Image(data.transpose(2, 1, 0), np.diag([*SPACING, 1.0]))
    path = tmp_path / f"vol{suffix}"
    nibabel.save(img, str(path))
    vol = open_volume(path)
    assert_volume(vol, data)
    assert vol.name == "vol"


def test_nifti_integer_scaling_stays_integer(tmp_path: Path) -> None:
    data = sample("u2")
    img = nibabel.Nifti1Image(data.transpose(2, 1, 0), np.diag([*SPACING, 1.0]))
    img.header.set_data_dtype(np.uint16)
    img.header.set_slope_inter(2.0, -1024.0)
    path = tmp_path / "scaled.nii"
    nibabel.save(img, str(path))
    # nibabel writes the array scaled back to the stored type; read what it stored and scale.
    stored = np.asarray(nibabel.load(str(path)).dataobj.get_unscaled()).transpose(2, 1, 0)
    vol = open_volume(path)
    assert vol.data.dtype == np.int16
    np.testing.assert_array_equal(vol.data, stored.astype(np.int32) * 2 - 1024)


# ---------------------------------------------------------------- DICOM

def write_dicom_series(directory: Path, data: np.ndarray, spacing=SPACING, *, slope=None, intercept=None,
                       positions: bool = True, normal_sign: float = 1.0, seed: int = 1) -> None:
    """Write one file per slice under shuffled names, so file order is not slice order."""
    directory.mkdir(parents=True, exist_ok=True)
    series = generate_uid()
    names = list(range(len(data)))
    random.Random(seed).shuffle(names)
    signed = data.dtype.kind == "i"
    for z, plane in enumerate(data):
        meta = FileMetaDataset()
        meta.MediaStorageSOPClassUID = MRImageStorage
        meta.MediaStorageSOPInstanceUID = generate_uid()
        meta.TransferSyntaxUID = ExplicitVRLittleEndian
        ds = Dataset()
        ds.file_meta = meta
        ds.SOPClassUID = MRImageStorage
        ds.SOPInstanceUID = meta.MediaStorageSOPInstanceUID
        ds.SeriesInstanceUID = series
        ds.Modality = "MR"
        ds.Rows, ds.Columns = plane.shape
        ds.PixelSpacing = [spacing[1], spacing[0]]
        ds.SliceThickness = spacing[2]
        if positions:
            # With normal_sign −1 the row/column cross product points down: slices must still stack
            # in order of position along that normal.
            ds.ImageOrientationPatient = [1, 0, 0, 0, normal_sign, 0]
            ds.ImagePositionPatient = [-10.0, 5.0, normal_sign * (3.0 + z * spacing[2])]
        ds.InstanceNumber = z + 1
        ds.SamplesPerPixel = 1
        ds.PhotometricInterpretation = "MONOCHROME2"
        ds.BitsAllocated = ds.BitsStored = 16
        ds.HighBit = 15
        ds.PixelRepresentation = 1 if signed else 0
        if slope is not None:
            ds.RescaleSlope = slope
            ds.RescaleIntercept = intercept
        ds.PixelData = plane.astype("<i2" if signed else "<u2").tobytes()
        ds.save_as(str(directory / f"img{names[z]:03d}.dcm"), enforce_file_format=True)


@pytest.mark.parametrize("normal_sign", [1.0, -1.0])
def test_dicom_series_round_trip_and_slice_order(tmp_path: Path, normal_sign: float) -> None:
    data = sample("u2")
    write_dicom_series(tmp_path / "series", data, normal_sign=normal_sign)
    vol = open_volume(tmp_path / "series")
    assert_volume(vol, data)
    assert vol.name == "series"


def test_dicom_instance_number_fallback(tmp_path: Path) -> None:
    data = sample("i2")
    write_dicom_series(tmp_path / "s", data, positions=False)
    assert_volume(open_volume(tmp_path / "s"), data)  # z spacing from SliceThickness


def test_dicom_rescale_integer_gives_i2(tmp_path: Path) -> None:
    data = sample("u2")
    write_dicom_series(tmp_path / "ct", data, slope=1, intercept=-1024)
    vol = open_volume(tmp_path / "ct")
    assert_volume(vol, (data.astype(np.int32) - 1024).astype(np.int16))


def test_dicom_rescale_fractional_gives_f4(tmp_path: Path) -> None:
    data = sample("u2")
    write_dicom_series(tmp_path / "pet", data, slope=0.5, intercept=1.25)
    vol = open_volume(tmp_path / "pet")
    assert_volume(vol, (data * 0.5 + 1.25).astype(np.float32))


# ---------------------------------------------------------------- VTK XML ImageData

VTK_TYPE = {"u1": "UInt8", "u2": "UInt16", "i2": "Int16", "f4": "Float32", "f8": "Float64"}


def write_vti(path: Path, data: np.ndarray, spacing=SPACING, *, mode: str = "appended-zlib",
              header_type: str = "UInt64", big_endian: bool = False, block_size: int = 64) -> None:
    """A minimal VTK XML ImageData writer (the layout from VTK's file-format documentation)."""
    order = ">" if big_endian else "<"
    word = order + ("u8" if header_type == "UInt64" else "u4")
    payload = data.astype(order + data.dtype.str[1:]).tobytes()
    compressed = mode.endswith("zlib")
    if compressed:
        blocks = [zlib.compress(payload[i:i + block_size]) for i in range(0, len(payload), block_size)]
        last = len(payload) % block_size
        header = np.array([len(blocks), block_size, last, *map(len, blocks)], dtype=word).tobytes()
        body = b"".join(blocks)
    else:
        header = np.array([len(payload)], dtype=word).tobytes()
        body = payload
    nz, ny, nx = data.shape
    extent = f"0 {nx - 1} 0 {ny - 1} 0 {nz - 1}"
    attrs = f'type="{VTK_TYPE[data.dtype.str[1:]]}" Name="density"'
    if mode == "ascii":
        array = f'<DataArray {attrs} format="ascii">{" ".join(map(str, data.ravel().tolist()))}</DataArray>'
        tail, compressor = b"", ""
    elif mode.startswith("appended"):
        array = f'<DataArray {attrs} format="appended" offset="0"/>'
        tail = b'  <AppendedData encoding="raw">\n   _' + header + body + b"\n  </AppendedData>\n"
    else:
        # Inline binary: a compressed array's header is its own base64 stream; an uncompressed one
        # is encoded together with its data (both as VTK writes them).
        text = (base64.b64encode(header) + base64.b64encode(body)) if compressed else base64.b64encode(header + body)
        array = f'<DataArray {attrs} format="binary">{text.decode()}</DataArray>'
        tail = b""
    if mode != "ascii":
        compressor = ' compressor="vtkZLibDataCompressor"' if compressed else ""
    xml = (f'<?xml version="1.0"?>\n<VTKFile type="ImageData" version="1.0" '
           f'byte_order="{"BigEndian" if big_endian else "LittleEndian"}" header_type="{header_type}"{compressor}>\n'
           f'  <ImageData WholeExtent="{extent}" Origin="0 0 0" Spacing="{" ".join(map(str, spacing))}">\n'
           f'    <Piece Extent="{extent}">\n      <PointData Scalars="density">\n        {array}\n'
           f'      </PointData>\n      <CellData/>\n    </Piece>\n  </ImageData>\n').encode()
    path.write_bytes(xml + tail + b"</VTKFile>\n")


@pytest.mark.parametrize("mode", ["appended-zlib", "appended-raw", "binary-zlib", "binary-raw", "ascii"])
@pytest.mark.parametrize("header_type", ["UInt32", "UInt64"])
def test_vti_round_trip(tmp_path: Path, mode: str, header_type: str) -> None:
    data = sample("u2")
    path = tmp_path / "vol.vti"
    write_vti(path, data, mode=mode, header_type=header_type)
    assert_volume(open_volume(path), data)


@pytest.mark.parametrize("dtype", ["u1", "i2", "f4", "f8"])
def test_vti_big_endian_types(tmp_path: Path, dtype: str) -> None:
    data = sample(dtype)
    path = tmp_path / "be.vti"
    write_vti(path, data, big_endian=True, block_size=50)  # 50 does not divide the size: partial last block
    assert_volume(open_volume(path), data, dtype="f4" if dtype == "f8" else dtype)


# ---------------------------------------------------------------- image stacks

def write_image(path: Path, pixels: np.ndarray) -> None:
    out = oiio.ImageOutput.create(str(path))
    spec = oiio.ImageSpec(pixels.shape[1], pixels.shape[0], 1, str(pixels.dtype))
    assert out.open(str(path), spec), oiio.geterror()
    # (H, W, 1): OpenImageIO's Python binding reads a 2D array as if it were (W, H).
    assert out.write_image(pixels[:, :, None])
    out.close()


@pytest.mark.parametrize("ext,dtype", [(".tif", "uint16"), (".png", "uint8")])
def test_image_stack_natural_order(tmp_path: Path, ext: str, dtype: str) -> None:
    nz = 12  # past 9 so "slice10" would sort before "slice2" in plain name order
    y, x = np.mgrid[0:NY, 0:NX]
    data = np.stack([i * 7 + 3 * y + x for i in range(nz)]).astype(dtype)
    stack_dir = tmp_path / "stack"
    stack_dir.mkdir()
    for i, plane in enumerate(data):
        write_image(stack_dir / f"slice{i + 1}{ext}", plane)
    vol = open_volume(stack_dir, spacing=SPACING)
    assert_volume(vol, data)
    assert open_volume(stack_dir).spacing == (1.0, 1.0, 1.0)


def test_multipage_tiff(tmp_path: Path) -> None:
    data = sample("u2")
    path = tmp_path / "pages.tif"
    out = oiio.ImageOutput.create(str(path))
    specs = [oiio.ImageSpec(NX, NY, 1, "uint16") for _ in range(NZ)]
    assert out.open(str(path), specs), oiio.geterror()
    for z, plane in enumerate(data):
        if z:
            assert out.open(str(path), specs[z], "AppendSubimage")
        assert out.write_image(plane[:, :, None])
    out.close()
    assert_volume(open_volume(path, spacing=SPACING), data)


# ---------------------------------------------------------------- npy and dtype conversion

@pytest.mark.parametrize("src,expected", [("u1", "u1"), ("u2", "u2"), ("i2", "i2"), ("f4", "f4"),
                                          ("i1", "i2"), ("u4", "f4"), ("i8", "f4"), ("f8", "f4"),
                                          ("f2", "f4"), (">u2", "u2"), (">f4", "f4")])
def test_npy_dtype_conversion(tmp_path: Path, src: str, expected: str) -> None:
    data = sample(src.lstrip(">")).astype(src) if src != "i1" else (sample("i2") % 100).astype("i1")
    path = tmp_path / "vol.npy"
    np.save(path, data)
    vol = open_volume(path, spacing=SPACING)
    assert_volume(vol, data.astype(expected), dtype=expected)


def test_float_nonfinite_replaced(tmp_path: Path) -> None:
    data = sample("f4")
    data[1, 2, 3] = np.nan
    path = tmp_path / "nan.npy"
    np.save(path, data)
    vol = open_volume(path)
    assert vol.nonfinite_replaced == 1 and np.isfinite(vol.data).all()


# ---------------------------------------------------------------- bad files

def message(exc: pytest.ExceptionInfo) -> str:
    return str(exc.value)


def test_truncated_raw_names_file_and_sizes(tmp_path: Path) -> None:
    path = tmp_path / "short.raw"
    path.write_bytes(b"\0" * 100)
    with pytest.raises(VolumeError) as exc:
        read_raw(path, dims=(NX, NY, NZ), dtype="u2")
    assert "short.raw" in message(exc) and str(NX * NY * NZ * 2) in message(exc) and "100" in message(exc)


def test_raw_without_dims(tmp_path: Path) -> None:
    path = tmp_path / "mystery.raw"
    path.write_bytes(b"\0" * 64)
    with pytest.raises(VolumeError, match="mystery.raw.*dims"):
        open_volume(path)


def test_garbage_nrrd_header(tmp_path: Path) -> None:
    path = tmp_path / "bad.nrrd"
    path.write_bytes(b"NRRD0004\nthis is not a field\n\x00\x01garbage")
    with pytest.raises(VolumeError, match="bad.nrrd"):
        open_volume(path)


def test_not_nrrd_at_all(tmp_path: Path) -> None:
    path = tmp_path / "fake.nrrd"
    path.write_bytes(b"hello world")
    with pytest.raises(VolumeError, match="fake.nrrd"):
        open_volume(path)


def test_truncated_gzip_nrrd(tmp_path: Path) -> None:
    path = tmp_path / "cut.nrrd"
    nrrd.write(str(path), sample("u2"), {"encoding": "gzip"}, index_order="C")
    path.write_bytes(path.read_bytes()[:-40])
    with pytest.raises(VolumeError, match="cut.nrrd"):
        open_volume(path)


def test_detached_header_missing_data(tmp_path: Path) -> None:
    path = tmp_path / "lonely.nhdr"
    path.write_text("NRRD0004\ntype: uint8\ndimension: 3\nsizes: 4 5 6\nencoding: raw\ndata file: gone.raw\n")
    with pytest.raises(VolumeError, match="lonely.nhdr"):
        open_volume(path)


def test_missing_file() -> None:
    with pytest.raises(VolumeError, match="does-not-exist.nrrd"):
        open_volume("/nonexistent/does-not-exist.nrrd")


def test_empty_directory(tmp_path: Path) -> None:
    empty = tmp_path / "empty_dir"
    empty.mkdir()
    with pytest.raises(VolumeError, match="empty_dir"):
        open_volume(empty)


def test_unsupported_dtype(tmp_path: Path) -> None:
    path = tmp_path / "complex.npy"
    np.save(path, np.zeros((3, 3, 3), dtype=np.complex64))
    with pytest.raises(VolumeError, match="complex.npy.*unsupported"):
        open_volume(path)
    with pytest.raises(VolumeError, match="x.raw.*unsupported voxel type"):
        (tmp_path / "x.raw").write_bytes(b"\0" * 8)
        read_raw(tmp_path / "x.raw", dims=(2, 2, 2), dtype="c8")


def test_not_3d(tmp_path: Path) -> None:
    path = tmp_path / "flat.npy"
    np.save(path, np.zeros((4, 4), dtype=np.uint8))
    with pytest.raises(VolumeError, match="flat.npy.*3D"):
        open_volume(path)


def test_truncated_and_garbage_vti(tmp_path: Path) -> None:
    path = tmp_path / "cut.vti"
    write_vti(path, sample("u2"))
    path.write_bytes(path.read_bytes()[:-60])
    with pytest.raises(VolumeError, match="cut.vti"):
        open_volume(path)
    garbage = tmp_path / "garbage.vti"
    garbage.write_bytes(b"<VTKFile type='ImageData'><ImageData WholeExtent='0 1'")
    with pytest.raises(VolumeError, match="garbage.vti"):
        open_volume(garbage)


def test_corrupt_zlib_block_vti(tmp_path: Path) -> None:
    path = tmp_path / "corrupt.vti"
    write_vti(path, sample("u2"), block_size=1 << 16)
    blob = bytearray(path.read_bytes())
    at = blob.index(b"_") + 1 + 8 * 4 + 10  # inside the first compressed block
    blob[at:at + 8] = b"\xff" * 8
    path.write_bytes(bytes(blob))
    with pytest.raises(VolumeError, match="corrupt.vti"):
        open_volume(path)


def test_corrupt_dicom_slice(tmp_path: Path) -> None:
    write_dicom_series(tmp_path / "s", sample("u2"))
    victim = sorted((tmp_path / "s").iterdir())[2]
    victim.write_bytes(victim.read_bytes()[:400])
    with pytest.raises(VolumeError, match=victim.name):
        open_volume(tmp_path / "s")


def test_single_slice_points_to_directory(tmp_path: Path) -> None:
    write_dicom_series(tmp_path / "s", sample("u2"))
    one = sorted((tmp_path / "s").iterdir())[0]
    with pytest.raises(VolumeError, match=f"{one.name}.*directory"):
        open_volume(one)


def test_garbage_dat(tmp_path: Path) -> None:
    path = tmp_path / "bad.dat"
    path.write_text("this has no colon\n")
    with pytest.raises(VolumeError, match="bad.dat"):
        open_volume(path)


def test_spacing_option_overrides_the_file(tmp_path: Path) -> None:
    path = tmp_path / "vol.nrrd"
    nrrd.write(str(path), sample("u1"), {"space directions": np.diag(SPACING)}, index_order="C")
    assert open_volume(path, spacing=(3, 2, 1)).spacing == (3.0, 2.0, 1.0)
    with pytest.raises(VolumeError, match="vol.nrrd.*spacing"):
        open_volume(path, spacing=(1, -2, 1))


def test_options_for_headered_files_are_refused(tmp_path: Path) -> None:
    path = tmp_path / "vol.npy"
    np.save(path, sample("u1"))
    with pytest.raises(VolumeError, match="vol.npy.*only apply to raw"):
        open_volume(path, dims=(1, 2, 3))
    with pytest.raises(VolumeError, match="vol.npy.*unknown option"):
        open_volume(path, colour="red")


def test_inviwo_dat(tmp_path: Path) -> None:
    data = sample("u2")
    data.astype(">u2").tofile(tmp_path / "v.raw")
    (tmp_path / "v.dat").write_text(f"ObjectFileName: v.raw\nResolution: {NX} {NY} {NZ}\n"
                                    f"SliceThickness: {' '.join(map(str, SPACING))}\n"
                                    "Format: USHORT\nByteOrder: BigEndian\n")
    assert_volume(open_volume(tmp_path / "v.dat"), data)


# ---------------------------------------------------------------- list_datasets

def test_list_datasets_mixed_folder(tmp_path: Path) -> None:
    np.save(tmp_path / "a.npy", sample("u1"))
    nrrd.write(str(tmp_path / "b.nhdr"), sample("u1"), {"encoding": "raw"}, detached_header=True,
               index_order="C")
    write_dicom_series(tmp_path / "ct", sample("u2"))
    (tmp_path / "notes.txt").write_text("not a volume")
    (tmp_path / "stray.raw").write_bytes(b"\0" * 10)  # no header, no dims in its name
    (tmp_path / "nested").mkdir()
    np.save(tmp_path / "nested" / "c.npy", sample("u1"))
    entries = list_datasets(tmp_path)
    assert [e["path"] for e in entries] == ["a.npy", "b.nhdr", "ct", "nested/c.npy"]
    by_path = {e["path"]: e for e in entries}
    assert by_path["ct"]["name"] == "ct"
    assert by_path["b.nhdr"]["bytes"] == (tmp_path / "b.nhdr").stat().st_size + NX * NY * NZ
    for e in entries:
        assert open_volume(tmp_path / e["path"]).dims == (NX, NY, NZ)


# ---------------------------------------------------------------- the shared datasets

def shared_datasets() -> Path:
    env = os.environ.get("VOLSERVE_SHARED")
    base = Path(env) if env else Path(__file__).resolve().parents[1].parent / "shared"
    return base / "datasets"


SHARED = shared_datasets()
needs_shared = pytest.mark.skipif(not SHARED.is_dir(), reason=f"{SHARED} not present")

# (file, dims X×Y×Z, dtype, spacing) from shared/datasets/README.md
SHARED_TABLE = [
    ("nucleon.nhdr", (41, 41, 41), "u1", (1, 1, 1)),
    ("neghip.nrrd", (64, 64, 64), "u1", (1, 1, 1)),
    ("hydrogenatom.nhdr", (128, 128, 128), "u1", (1, 1, 1)),
    ("hydrogenatom.dat", (128, 128, 128), "u1", (1, 1, 1)),
    ("engine.nrrd", (256, 256, 128), "u1", (1, 1, 1)),
    ("aneurism.vti", (256, 256, 256), "u1", (1, 1, 1)),
    ("tooth.nrrd", (103, 94, 161), "u1", (1, 1, 1)),
    ("cthead.nrrd", (256, 256, 113), "u2", (1, 1, 2)),
    ("walnut.nhdr", (128, 96, 114), "u2", (0.015625, 0.015625, 0.015625)),
    ("stent.npy", (128, 128, 256), "i2", (1, 1, 1)),
    ("carotid.nrrd", (76, 49, 45), "f4", (1, 1, 1)),
    ("mr-series", (512, 512, 40), "u2", (0.41015625, 0.41015625, 1.5)),
]


@needs_shared
@pytest.mark.parametrize("name,dims,dtype,spacing", SHARED_TABLE, ids=[t[0] for t in SHARED_TABLE])
def test_shared_dataset(name: str, dims, dtype: str, spacing) -> None:
    vol = open_volume(SHARED / name)
    assert vol.dims == dims
    assert vol.data.dtype == np.dtype(dtype) and vol.data.dtype.isnative
    assert vol.spacing == pytest.approx(spacing, rel=1e-6)
    lo, hi = vol.value_range
    assert hi > lo  # decoded, not zeros (catches a wrong byte order on the big-endian files)


@needs_shared
def test_shared_big_endian_values_are_plausible() -> None:
    # cthead holds 12-bit CT values: a byte-swapped read would exceed 4095.
    assert open_volume(SHARED / "cthead.nrrd").value_range[1] <= 4095
    carotid = open_volume(SHARED / "carotid.nrrd")
    assert 0 <= carotid.value_range[0] and carotid.value_range[1] < 1e4


@needs_shared
def test_shared_mr_series_slice_order() -> None:
    files = sorted((SHARED / "mr-series").glob("*.dcm"))
    heads = [pydicom.dcmread(str(f), stop_before_pixels=True) for f in files]
    z = [float(h.ImagePositionPatient[2]) for h in heads]
    first = min(range(len(files)), key=lambda i: z[i])
    vol = open_volume(SHARED / "mr-series")
    np.testing.assert_array_equal(vol.data[0], pydicom.dcmread(str(files[first])).pixel_array)


@needs_shared
def test_shared_list_datasets() -> None:
    paths = [e["path"] for e in list_datasets(SHARED)]
    assert paths == sorted(["nucleon.nhdr", "neghip.nrrd", "hydrogenatom.nhdr", "engine.nrrd", "aneurism.vti",
                            "tooth.nrrd", "cthead.nrrd", "walnut.nhdr", "stent.npy", "carotid.nrrd",
                            "mr-series"])
    assert all(e["bytes"] > 0 for e in list_datasets(SHARED))
