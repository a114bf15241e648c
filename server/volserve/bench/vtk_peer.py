"""VTK's vtkGPUVolumeRayCastMapper as a peer: same volume, TF, camera, sample distance, image size.

Runs in its own (spawned) process so VTK's EGL context never meets ours. VTK composites
with opacity corrected per ``ScalarOpacityUnitDistance``; set to our reference step D0
it integrates the same exponential-extinction form (alpha_i = 1 - exp(-tau dt)).
"""

from __future__ import annotations

import os
import time

import numpy as np


def available() -> bool:
    try:
        import vtkmodules  # noqa: F401
        return True
    except ImportError:
        return False


def render_vtk(data: np.ndarray, spacing: tuple, rgba: np.ndarray, xs: np.ndarray, camera: dict,
               width: int, height: int, step: float, repeat: int) -> tuple[list[float], np.ndarray, str]:
    """Returns (ms per frame incl. read-back, premultiplied RGBA float image row 0 at top, GL renderer).

    ``xs``/``rgba``: the TF as points (data value, straight RGBA per unit distance D0); VTK
    tabulates them into its own tables, whose resolution is then part of VTK's error.
    """
    os.environ.setdefault("VTK_DEFAULT_OPENGL_WINDOW", "vtkEGLRenderWindow")
    import vtkmodules.vtkRenderingOpenGL2  # noqa: F401
    import vtkmodules.vtkRenderingVolumeOpenGL2  # noqa: F401
    from vtkmodules.util import numpy_support
    from vtkmodules.vtkCommonCore import vtkFloatArray
    from vtkmodules.vtkCommonDataModel import vtkImageData, vtkPiecewiseFunction
    from vtkmodules.vtkRenderingCore import (vtkColorTransferFunction, vtkRenderer, vtkRenderWindow, vtkVolume,
                                             vtkVolumeProperty)
    from vtkmodules.vtkRenderingVolumeOpenGL2 import vtkOpenGLGPUVolumeRayCastMapper

    nz, ny, nx = data.shape
    img = vtkImageData()
    img.SetDimensions(nx, ny, nz)
    img.SetSpacing(*spacing)
    img.SetOrigin(*(-(np.array([nx, ny, nz]) - 1) / 2 * np.array(spacing)))
    # numpy_to_vtk copies the bytes as they are: big-endian data (cthead) must be native first.
    arr = numpy_support.numpy_to_vtk(np.ascontiguousarray(data, dtype=data.dtype.newbyteorder("=")).ravel(), deep=True)
    img.GetPointData().SetScalars(arr)

    color, opacity = vtkColorTransferFunction(), vtkPiecewiseFunction()
    for x, (r, g, b, a) in zip(np.asarray(xs, dtype=np.float64), rgba):
        color.AddRGBPoint(float(x), float(r), float(g), float(b))
        opacity.AddPoint(float(x), float(a))
    prop = vtkVolumeProperty()
    prop.SetColor(color)
    prop.SetScalarOpacity(opacity)
    prop.SetInterpolationTypeToLinear()
    prop.ShadeOff()
    prop.SetScalarOpacityUnitDistance(float(min(spacing)))

    mapper = vtkOpenGLGPUVolumeRayCastMapper()
    mapper.SetInputData(img)
    mapper.SetAutoAdjustSampleDistances(0)
    mapper.SetSampleDistance(float(step))
    mapper.SetUseJittering(0)
    mapper.SetBlendModeToComposite()
    vol = vtkVolume()
    vol.SetMapper(mapper)
    vol.SetProperty(prop)

    ren = vtkRenderer()
    ren.SetBackground(0, 0, 0)
    ren.SetBackgroundAlpha(0.0)
    ren.AddVolume(vol)
    win = vtkRenderWindow()
    win.SetOffScreenRendering(1)
    win.SetAlphaBitPlanes(1)
    win.SetMultiSamples(0)
    win.AddRenderer(ren)
    win.SetSize(width, height)
    cam = ren.GetActiveCamera()
    cam.SetPosition(*camera["position"])
    cam.SetFocalPoint(*camera["target"])
    cam.SetViewUp(*camera["up"])
    if camera.get("projection") == "orthographic":
        cam.ParallelProjectionOn()
        cam.SetParallelScale(camera["height"] / 2)
    else:
        cam.SetViewAngle(camera["fov"])
    ren.ResetCameraClippingRange()
    buf = vtkFloatArray()
    times = []
    for i in range(repeat + 1):
        t0 = time.perf_counter()
        win.Render()
        win.GetRGBAPixelData(0, 0, width - 1, height - 1, 0, buf)
        dt = (time.perf_counter() - t0) * 1e3
        if i > 0:  # the first frame uploads the volume and compiles shaders
            times.append(dt)
    pix = numpy_support.vtk_to_numpy(buf).reshape(height, width, 4)[::-1].astype(np.float32)
    # VTK's framebuffer holds colour composited over black (= premultiplied) and alpha.
    return times, np.ascontiguousarray(pix), win.ReportCapabilities().split("\n")[1:4].__str__()
