"""Orientation (issue 11 item 4): what each format carries becomes LPS direction and origin, and the
renderers draw the volume in patient space, so a standard view shows the face it names.

The oracle for the readers is the header written by hand; for the renderers an oriented phantom
(a block with a marker on its anterior face, at the patient's right and top) stored under several
direction matrices must render like the same phantom stored on an identity grid, and the
anterior view must show the marker where a person facing the patient sees it.
"""

from __future__ import annotations

import math
from pathlib import Path

import nibabel
import nrrd as pynrrd
import numpy as np
import pydicom
import pytest
from pydicom.dataset import Dataset, FileMetaDataset
from pydicom.uid import CTImageStorage, ExplicitVRLittleEndian, generate_uid

from volserve.render.camera import STANDARD_VIEWS, view_camera
from volserve.render.reference import error_metrics, render_reference
from volserve.render.scene import Scene
from volserve.volume import Volume, VolumeError
from volserve.volume.formats.orientation import axes_direction
from volserve.volume.model import axis_codes
from volserve.volume.readers import open_volume

RAS = np.diag([-1.0, -1.0, 1.0])   # RAS <-> LPS


def rotation(axis, deg) -> np.ndarray:
    a = np.asarray(axis, dtype=np.float64)
    a /= np.linalg.norm(a)
    c, s = math.cos(math.radians(deg)), math.sin(math.radians(deg))
    k = np.array([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]])
    return np.eye(3) * c + s * k + (1 - c) * np.outer(a, a)


# -- readers, one hand-made header per format ---------------------------------------------------

def test_nifti_sform_is_read_in_lps(tmp_path: Path) -> None:
    data = np.arange(4 * 5 * 6, dtype=np.int16).reshape(4, 5, 6)   # nibabel order (i, j, k)
    rot = rotation((1, 2, 3), 40)
    aff = np.eye(4)
    aff[:3, :3] = rot @ np.diag([0.5, 0.75, 2.0])
    aff[:3, 3] = (10.0, -20.0, 30.0)
    img = nibabel.Nifti1Image(data, aff)
    img.header.set_sform(aff, code=1)
    img.header.set_qform(np.diag([9.0, 9.0, 9.0, 1.0]), code=1)   # the sform wins when both are set
    nibabel.save(img, tmp_path / "a.nii.gz")
    vol = open_volume(tmp_path / "a.nii.gz")
    assert vol.spacing == pytest.approx((0.5, 0.75, 2.0))
    np.testing.assert_allclose(vol.direction, RAS @ rot, atol=1e-6)
    np.testing.assert_allclose(vol.origin, RAS @ [10.0, -20.0, 30.0], atol=1e-6)
    assert vol.orientation == "nifti-sform"
    # Voxel (i, j, k) of the file is data[k, j, i] and sits where the affine puts it.
    ijk = np.array([3, 1, 4])
    assert vol.data[4, 1, 3] == data[3, 1, 4]
    p = np.asarray(vol.origin) + np.asarray(vol.direction) @ (np.asarray(vol.spacing) * ijk)
    np.testing.assert_allclose(p, RAS @ (aff[:3, :3] @ ijk + aff[:3, 3]), atol=1e-6)


def test_nifti_qform_without_sform_and_neither(tmp_path: Path) -> None:
    data = np.zeros((3, 4, 5), dtype=np.uint8)
    aff = np.diag([-2.0, 3.0, 4.0, 1.0])   # LAS storage: x flipped (FSL's radiological order)
    aff[:3, 3] = (5.0, 6.0, 7.0)
    img = nibabel.Nifti1Image(data, aff)
    img.header.set_sform(aff, code=0)
    img.header.set_qform(aff, code=1)
    nibabel.save(img, tmp_path / "q.nii")
    vol = open_volume(tmp_path / "q.nii")
    assert vol.orientation == "nifti-qform" and axis_codes(vol.direction) == "LAS"
    assert np.linalg.det(vol.direction) == pytest.approx(-1.0)   # a reflection: rendered without mirroring
    assert vol.spacing == pytest.approx((2.0, 3.0, 4.0))

    nibabel.save(nibabel.Nifti1Image(data, None), tmp_path / "none.nii")   # both codes 0
    vol = open_volume(tmp_path / "none.nii")
    assert vol.orientation == "default" and vol.direction == ((1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0))


def test_nifti_shear_becomes_the_nearest_rotation(tmp_path: Path) -> None:
    aff = np.array([[1.0, 0.05, 0.0, 0.0], [0.0, 1.0, 0.0, 0.0], [0.0, 0.0, 1.0, 0.0], [0, 0, 0, 1.0]])
    img = nibabel.Nifti1Image(np.zeros((3, 3, 3), dtype=np.uint8), aff)
    img.header.set_sform(aff, code=2)
    nibabel.save(img, tmp_path / "s.nii")
    vol = open_volume(tmp_path / "s.nii")
    d = np.asarray(vol.direction)
    np.testing.assert_allclose(d.T @ d, np.eye(3), atol=1e-9)
    assert np.abs(d - RAS @ np.eye(3)).max() < 0.05


@pytest.mark.parametrize("space,flip", [("right-anterior-superior", (-1, -1, 1)), ("left-posterior-superior", (1, 1, 1)),
                                        ("left-anterior-superior", (1, -1, 1)), ("RAS", (-1, -1, 1))])
def test_nrrd_space_directions_and_origin(tmp_path: Path, space: str, flip) -> None:
    rot = rotation((0, 1, 1), 25)
    dirs = rot @ np.diag([0.3, 0.4, 1.2])
    header = {"space": space, "space directions": dirs.T, "space origin": np.array([1.0, 2.0, 3.0]),
              "kinds": ["domain"] * 3}
    data = np.arange(5 * 6 * 7, dtype=np.uint16).reshape(5, 6, 7)   # C order: (Z, Y, X)
    pynrrd.write(str(tmp_path / "a.nrrd"), data, header, index_order="C")
    vol = open_volume(tmp_path / "a.nrrd")
    f = np.diag(np.asarray(flip, dtype=np.float64))
    np.testing.assert_allclose(vol.direction, f @ rot, atol=1e-9)
    np.testing.assert_allclose(vol.origin, f @ [1.0, 2.0, 3.0], atol=1e-12)
    assert vol.spacing == pytest.approx((0.3, 0.4, 1.2))
    assert vol.orientation.startswith("nrrd-")


def test_nrrd_without_space_and_unknown_space(tmp_path: Path) -> None:
    data = np.zeros((3, 4, 5), dtype=np.uint8)
    pynrrd.write(str(tmp_path / "plain.nrrd"), data, {"space dimension": 3, "space directions": np.diag([1.0, 1.0, 2.0])},
                 index_order="C")
    vol = open_volume(tmp_path / "plain.nrrd")
    assert vol.orientation == "default" and vol.spacing == (1.0, 1.0, 2.0)
    pynrrd.write(str(tmp_path / "odd.nrrd"), data, {"space": "scanner-xyz", "space directions": -np.eye(3)}, index_order="C")
    assert axis_codes(open_volume(tmp_path / "odd.nrrd").direction) == "RAI"
    text = (tmp_path / "odd.nrrd").read_bytes().replace(b"space: scanner-xyz", b"space: 3D-left-handed")
    (tmp_path / "bad.nrrd").write_bytes(text)
    with pytest.raises(VolumeError, match="space"):
        open_volume(tmp_path / "bad.nrrd")


def write_dicom(directory: Path, data: np.ndarray, direction: np.ndarray, spacing, origin, *, modality="CT",
                slope=1.0, intercept=0.0) -> None:
    """One CT slice per file; ``direction``'s columns are the row, column and slice directions (LPS)."""
    directory.mkdir(parents=True, exist_ok=True)
    series = generate_uid()
    direction = np.asarray(direction, dtype=np.float64)
    for k, plane in enumerate(data):
        meta = FileMetaDataset()
        meta.MediaStorageSOPClassUID = CTImageStorage
        meta.MediaStorageSOPInstanceUID = generate_uid()
        meta.TransferSyntaxUID = ExplicitVRLittleEndian
        ds = Dataset()
        ds.file_meta = meta
        ds.SOPClassUID, ds.SOPInstanceUID, ds.SeriesInstanceUID = CTImageStorage, meta.MediaStorageSOPInstanceUID, series
        ds.Modality = modality
        ds.Rows, ds.Columns = plane.shape
        ds.PixelSpacing = [spacing[1], spacing[0]]
        ds.SliceThickness = spacing[2]
        ds.ImageOrientationPatient = [float(v) for v in (*direction[:, 0], *direction[:, 1])]
        ds.ImagePositionPatient = [float(v) for v in np.asarray(origin) + direction[:, 2] * spacing[2] * k]
        ds.InstanceNumber = len(data) - k   # reversed on purpose: positions decide the order
        ds.SamplesPerPixel = 1
        ds.PhotometricInterpretation = "MONOCHROME2"
        ds.BitsAllocated = ds.BitsStored = 16
        ds.HighBit = 15
        ds.PixelRepresentation = 0
        ds.RescaleSlope, ds.RescaleIntercept = slope, intercept
        ds.PixelData = plane.astype("<u2").tobytes()
        ds.save_as(str(directory / f"s{(k * 7919) % 1000:03d}.dcm"), enforce_file_format=True)


def test_dicom_orientation_and_position(tmp_path: Path) -> None:
    d = rotation((0, 0, 1), 30) @ rotation((1, 0, 0), -10)     # an oblique, right-handed acquisition
    data = np.arange(4 * 5 * 6, dtype=np.uint16).reshape(4, 5, 6)
    write_dicom(tmp_path / "ct", data, d, (0.7, 0.8, 2.5), (-50.0, 20.0, 100.0))
    vol = open_volume(tmp_path / "ct")
    np.testing.assert_allclose(vol.direction, d, atol=1e-6)
    np.testing.assert_allclose(vol.origin, (-50.0, 20.0, 100.0), atol=1e-6)
    assert vol.spacing == pytest.approx((0.7, 0.8, 2.5))
    np.testing.assert_array_equal(vol.data, data)
    assert vol.orientation == "dicom"


def test_vti_direction_and_origin(tmp_path: Path) -> None:
    rot = rotation((1, 1, 0), 60)
    data = np.arange(2 * 3 * 4, dtype=np.uint8).reshape(2, 3, 4)
    values = " ".join(str(v) for v in data.ravel())
    direction = " ".join(f"{v:.17g}" for v in rot.ravel())   # row-major; columns are the index axes
    (tmp_path / "a.vti").write_text(
        '<?xml version="1.0"?><VTKFile type="ImageData" version="1.0" byte_order="LittleEndian">'
        f'<ImageData WholeExtent="1 4 0 2 0 1" Origin="5 6 7" Spacing="0.5 1 2" Direction="{direction}">'
        '<Piece Extent="1 4 0 2 0 1"><PointData Scalars="v">'
        f'<DataArray type="UInt8" Name="v" format="ascii">{values}</DataArray></PointData></Piece>'
        '</ImageData></VTKFile>')
    vol = open_volume(tmp_path / "a.vti")
    np.testing.assert_allclose(vol.direction, rot, atol=1e-9)
    # WholeExtent starts at i = 1: the first voxel lies one step along i from Origin.
    np.testing.assert_allclose(vol.origin, np.array([5.0, 6.0, 7.0]) + rot @ [0.5, 0.0, 0.0], atol=1e-9)
    assert vol.orientation == "vti"


def test_model_refuses_a_direction_that_is_not_orthonormal() -> None:
    with pytest.raises(VolumeError, match="orthonormal"):
        Volume(np.zeros((2, 2, 2), np.uint8), direction=((1, 0, 0), (0, 2, 0), (0, 0, 1)))
    assert Volume(np.zeros((2, 2, 2), np.uint8)).describe()["orientation"]["axes"] == "LPS"


def test_shared_cthead_and_mr_series_share_one_convention(datasets_dir: Path) -> None:
    """cthead carries no space, so it opens as LPS (what ITK assumes); a person who knows its
    layout (face at -y, vertex at slice 0: RPI) names the axes when opening it. The MR series
    carries its DICOM tags. Then both have superior at world +z and anterior at world -y."""
    raw = open_volume(datasets_dir / "cthead.nrrd")
    assert axis_codes(raw.direction) == "LPS" and raw.orientation == "default"
    ct = open_volume(datasets_dir / "cthead.nrrd", orientation="RPI")
    assert axis_codes(ct.direction) == "RPI" and ct.orientation == "request: RPI"
    assert np.array_equal(ct.data, raw.data) and ct.origin == raw.origin
    mr = open_volume(datasets_dir / "mr-series")
    assert axis_codes(mr.direction) == "LPS" and mr.orientation == "dicom"
    assert mr.origin == pytest.approx((-106.32680907019, -123.07443807356, -32.000669002533))
    for vol in (ct, mr):
        d = np.asarray(vol.direction)
        assert (d @ [0, 0, 1])[2] != 0 and np.sign((d.T @ [0, 0, 1])[2]) == (1 if vol is mr else -1)


def test_orientation_option_is_checked(tmp_path: Path) -> None:
    np.save(tmp_path / "v.npy", np.zeros((3, 4, 5), np.uint8))
    assert axis_codes(open_volume(tmp_path / "v.npy", orientation="asr").direction) == "ASR"
    for bad in ("RLS", "XYZ", "RP"):
        with pytest.raises(VolumeError, match="orientation"):
            open_volume(tmp_path / "v.npy", orientation=bad)


# -- rendering in patient space --------------------------------------------------------------------

#: The phantom in LPS millimetres about its centre: a block with a marker on the anterior face
#: (y = -H), at the patient's right (-x) and top (+z).
H = 9.0
MARKER = np.array([-4.0, -H, 4.0])


def phantom(p: np.ndarray, smooth: bool = False) -> np.ndarray:
    if smooth:  # for shading: gradients without the jumps a float32 central difference amplifies
        r = np.linalg.norm(p / np.array([H, 0.8 * H, 0.7 * H]), axis=-1)
        body = 100.0 / (1.0 + np.exp((r - 1.0) * 8.0))
        marker = 150.0 * np.exp(-np.sum((p - MARKER) ** 2, axis=-1) / 8.0)
        return (body + marker).astype(np.float32)
    body = np.all(np.abs(p) <= H, axis=-1) * 100.0
    marker = (np.linalg.norm(p - MARKER, axis=-1) <= 3.0) * 150.0
    return (body + marker).astype(np.float32)


def stored(direction: np.ndarray, dims=(27, 29, 31), spacing=(1.0, 1.0, 1.0), smooth: bool = False) -> Volume:
    """The phantom sampled on a grid stored with ``direction`` (columns: voxel axes in LPS)."""
    d = np.asarray(direction, dtype=np.float64)
    n = np.asarray(dims, dtype=np.float64)
    s = np.asarray(spacing, dtype=np.float64)
    k, j, i = np.mgrid[0:dims[2], 0:dims[1], 0:dims[0]].astype(np.float64)
    ijk = np.stack([i, j, k], axis=-1)
    p = ((ijk - (n - 1) / 2) * s) @ d.T      # about the centre
    return Volume(phantom(p, smooth), spacing=tuple(s), direction=tuple(map(tuple, d)), origin=tuple(-(d @ ((n - 1) / 2 * s))))


#: Direction matrices: a permutation with flips (proper), one that reflects, cthead's RPI.
DIRECTIONS = {"ASR": axes_direction("ASR"), "LAS (reflection)": axes_direction("LAS"), "RPI": axes_direction("RPI")}
#: TF: the block nearly opaque grey (nothing shows through it), the marker opaque red.
TF = {"points": [{"x": 0, "rgba": [0, 0, 0, 0]}, {"x": 90, "rgba": [0.5, 0.5, 0.5, 0.0]},
                 {"x": 100, "rgba": [0.5, 0.5, 0.5, 0.3]}, {"x": 200, "rgba": [1, 0, 0, 0.3]},
                 {"x": 250, "rgba": [1, 0, 0, 1.0]}], "domain": [0, 250]}


def identity_twin(vol: Volume) -> Volume:
    """The same physical samples on a grid along the LPS axes (for signed permutations, exact)."""
    d = np.asarray(vol.direction)
    dims_lps = np.abs(d) @ np.asarray(vol.dims, dtype=np.float64)
    sp_lps = np.abs(d) @ np.asarray(vol.spacing)
    return stored(np.eye(3), tuple(int(round(v)) for v in dims_lps), tuple(sp_lps))


def scene_for(vol: Volume, view: str, **render) -> Scene:
    cam = view_camera(vol.extent, vol.direction, view, projection="orthographic")
    return Scene.from_json({"tf": TF, "render": {"ert": 0.0, "step": 0.5, "jitter": False, **render}}, default_camera=cam)


@pytest.mark.parametrize("name", list(DIRECTIONS))
def test_a_stored_direction_renders_like_the_identity_grid(renderer, name: str) -> None:
    vol = stored(DIRECTIONS[name])
    twin = identity_twin(vol)
    assert np.allclose(np.sort(vol.data.ravel()), np.sort(twin.data.ravel()))
    for view in ("anterior", "left", "superior"):
        a = renderer.render(scene_for(vol, view), vol, 40, 40)
        b = renderer.render(scene_for(twin, view), twin, 40, 40)
        m = error_metrics(a, b)
        assert m["rmse"] < 2e-3 and m["max_abs"] < 0.05, (name, view, m)


def red_centroid(img: np.ndarray) -> tuple[float, float, float] | None:
    """(share of red pixels, x, y) in [-1, 1] (x right, y up), or None without red."""
    red = (img[..., 0] > 0.3) & (img[..., 1] < 0.5 * img[..., 0])
    if red.sum() < 3:
        return None
    rows, cols = np.nonzero(red)
    h, w = red.shape
    return float(red.mean()), float(2 * (cols.mean() + 0.5) / w - 1), float(1 - 2 * (rows.mean() + 0.5) / h)


@pytest.mark.parametrize("name", list(DIRECTIONS))
def test_standard_views_show_the_faces_they_name(renderer, name: str) -> None:
    """Anterior: the marker at the image's upper left (the patient's right is on the viewer's
    left); posterior: hidden behind the block; superior: at the top edge (anterior up), on the
    right; from the right: anterior on the viewer's left; from the left: on the right."""
    vol = stored(DIRECTIONS[name])
    seen = {}
    for view in STANDARD_VIEWS:
        seen[view] = red_centroid(renderer.render(scene_for(vol, view), vol, 48, 48))
    front = seen["anterior"]
    assert front is not None and front[1] < -0.1 and front[2] > 0.1, seen
    assert seen["posterior"] is None, seen
    top = seen["superior"]   # seen from above with the nose up, the patient's right is on the right
    assert top is not None and top[2] > 0.3 and top[1] > 0.1, seen
    right = seen["right"]   # standing at the patient's right, their face is on the viewer's right
    assert right is not None and right[1] > 0.3 and right[2] > 0.1, seen
    assert seen["left"] is not None and seen["left"][1] < -0.3, seen   # the face on the viewer's left
    low = seen["inferior"]   # from the feet (radiological): anterior up, the patient's right on the left
    assert low is not None and low[2] > 0.3 and low[1] < -0.1, seen


def test_oblique_volume_matches_the_reference(renderer) -> None:
    """A rotated, reflecting direction with a world light and a clip plane: the planners' volume
    frame (camera, lights, planes as uniforms) against the float64 reference's rays mapped by
    numpy. Unshaded they agree to float32 rounding; shaded, the error is the float32 gradient's,
    no larger than for the same phantom on an identity grid."""
    def metrics(d, shading):
        vol = stored(d, dims=(18, 20, 16), smooth=True)
        sc = Scene.from_json({"tf": TF, "render": {"ert": 0.0, "step": 0.6, "shading": shading,
                                                   "clip_planes": [[0.3, -1.0, 0.2, 2.0]]},
                              "lights": [{"type": "directional", "space": "world", "direction": [0.2, 1.0, -0.4]}]},
                             default_camera=view_camera(vol.extent, vol.direction, "default"))
        ref = render_reference(sc, vol, 40, 40)
        assert ref[..., 3].max() > 0.2
        return error_metrics(renderer.render(sc, vol, 40, 40), ref)

    oblique = rotation((1, 2, 0.5), 35) @ np.diag([1.0, -1.0, 1.0])
    flat = metrics(oblique, False)
    assert flat["max_abs"] < 1e-3 and flat["rmse"] < 2e-5, flat
    lit, lit_identity = metrics(oblique, True), metrics(np.eye(3), True)
    assert lit["rmse"] < 1e-3 and lit["max_abs"] < 0.03, lit
    assert lit["rmse"] < 2 * lit_identity["rmse"], (lit, lit_identity)


def test_view_camera_fills_eighty_percent(renderer) -> None:
    """The box's projection spans 80% of the view (the larger of its width and height)."""
    vol = Volume(np.full((12, 30, 20), 200, np.uint8), spacing=(1.0, 1.0, 2.0))
    for projection in ("perspective", "orthographic"):
        cam = view_camera(vol.extent, vol.direction, "default", projection=projection)
        sc = Scene.from_json({"tf": {"points": [{"x": 0, "rgba": [1, 1, 1, 1]}, {"x": 255, "rgba": [1, 1, 1, 1]}]},
                              "render": {"skip_empty": False}}, default_camera=cam)
        a = renderer.render(sc, vol, 100, 100)[..., 3] > 0.5
        rows, cols = np.nonzero(a)
        span = max(rows.max() - rows.min() + 1, cols.max() - cols.min() + 1) / 100
        assert 0.76 <= span <= 0.82, (projection, span)


@pytest.mark.parametrize("fmt", ["nifti", "nrrd", "dicom"])
def test_files_with_orientation_show_the_marker_from_the_front(renderer, tmp_path: Path, fmt: str) -> None:
    """The phantom written with a non-identity orientation in each format reads back and, seen
    from the anterior standard view, shows the marker upper left, as its identity twin does."""
    d = axes_direction("ASR") if fmt == "dicom" else axes_direction("RIP")   # DICOM: right-handed only
    vol = stored(d, spacing=(0.9, 1.1, 1.3))
    data16 = np.rint(vol.data).astype(np.uint16)
    ijk_to_lps = np.asarray(vol.direction) * np.asarray(vol.spacing)
    if fmt == "nifti":
        aff = np.eye(4)
        aff[:3, :3] = RAS @ ijk_to_lps
        aff[:3, 3] = RAS @ np.asarray(vol.origin)
        img = nibabel.Nifti1Image(np.ascontiguousarray(data16.transpose(2, 1, 0)), aff)
        img.header.set_sform(aff, code=1)
        path = tmp_path / "p.nii.gz"
        nibabel.save(img, path)
    elif fmt == "nrrd":
        path = tmp_path / "p.nrrd"
        pynrrd.write(str(path), data16, {"space": "right-anterior-superior", "space directions": (RAS @ ijk_to_lps).T,
                                         "space origin": RAS @ np.asarray(vol.origin)}, index_order="C")
    else:
        path = tmp_path / "p"
        write_dicom(path, data16, np.asarray(vol.direction), vol.spacing, vol.origin)
    back = open_volume(path)
    np.testing.assert_allclose(back.direction, vol.direction, atol=1e-6)
    np.testing.assert_allclose(back.origin, vol.origin, atol=1e-4)
    front = red_centroid(renderer.render(scene_for(back, "anterior"), back, 48, 48))
    assert front is not None and front[1] < -0.1 and front[2] > 0.1, front
    assert red_centroid(renderer.render(scene_for(back, "posterior"), back, 48, 48)) is None
