"""The process's OpenCL context, queue and built programs: the one piece of global state volume-space compute has.

One context per process because building programs is slow (≈ 0.9 s per
program on PoCL before its disk cache warms) and contexts are heavy; worker
processes each get their own on first use. Device choice: ``VOLSERVE_CL_DEVICE``
if set, else the first GPU, else the first device of any kind (PoCL's CPU
device on machines without a GPU).

``VOLSERVE_CL_DEVICE`` accepts ``P:D`` (platform and device indices), ``D`` (an
index into all devices of all platforms, in platform order) or a
case-insensitive substring of "platform name device name".
"""

from __future__ import annotations

import os
import threading
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import pyopencl as cl

#: Where the ``.cl`` sources live; programs are loaded by file stem.
KERNEL_DIR = Path(__file__).with_name("kernels")

_lock = threading.Lock()
_context: ComputeContext | None = None
_context_pid: int | None = None


class ComputeError(RuntimeError):
    """No usable OpenCL device, or a kernel failed to build."""


@dataclass(eq=False)
class ComputeContext:
    """An OpenCL context on one device, its in-order queue, and the programs built for it."""

    context: cl.Context
    device: cl.Device
    queue: cl.CommandQueue
    _programs: dict[tuple[str, tuple[tuple[str, str], ...]], cl.Program] = field(default_factory=dict)
    _build_lock: threading.Lock = field(default_factory=threading.Lock)

    @property
    def has_fp64(self) -> bool:
        """Whether kernels may use ``double`` (PoCL and NVIDIA: yes; many integrated GPUs: no)."""
        return bool(self.device.double_fp_config) or "cl_khr_fp64" in self.device.extensions.split()

    def program(self, name: str, defines: Mapping[str, Any] | None = None) -> cl.Program:
        """The program built from ``kernels/NAME.cl`` with ``-D`` ``defines``, built once per process.

        The cache key includes the defines because kernels are specialised per
        voxel type (``VALUE_T``) and arithmetic precision (``REAL``).
        """
        key = (name, tuple(sorted((str(k), str(v)) for k, v in (defines or {}).items())))
        with self._build_lock:
            prog = self._programs.get(key)
            if prog is None:
                path = KERNEL_DIR / f"{name}.cl"
                if not path.is_file():
                    raise ComputeError(f"no kernel source {path}")
                options = [f"-D{k}={v}" for k, v in key[1]]
                try:
                    prog = cl.Program(self.context, path.read_text()).build(options=options)
                except cl.Error as e:
                    raise ComputeError(f"building {path.name} with {options} failed:\n{e}") from e
                self._programs[key] = prog
            return prog

    def device_info(self) -> dict[str, Any]:
        """JSON-ready description of the device, for ``server.hello`` and benchmark reports."""
        d = self.device
        return {
            "platform": d.platform.name.strip(),
            "name": d.name.strip(),
            "vendor": d.vendor.strip(),
            "version": d.version.strip(),
            "driver_version": d.driver_version.strip(),
            "type": _device_kind(d),
            "compute_units": int(d.max_compute_units),
            "global_mem_bytes": int(d.global_mem_size),
            "max_alloc_bytes": int(d.max_mem_alloc_size),
            "local_mem_bytes": int(d.local_mem_size),
            "max_work_group_size": int(d.max_work_group_size),
            "fp64": self.has_fp64,
        }


def _device_kind(device: cl.Device) -> str:
    # device.type is a bit set (PoCL's CPU device also carries DEFAULT); report the one kind that matters.
    for bit, name in ((cl.device_type.GPU, "gpu"), (cl.device_type.ACCELERATOR, "accelerator"),
                      (cl.device_type.CPU, "cpu")):
        if device.type & bit:
            return name
    return "other"


def cl_context() -> ComputeContext:
    """The process's compute context, created on first call (thread-safe).

    A child made by ``fork`` gets a fresh context: OpenCL handles do not survive
    a fork (render and job workers are spawned, but a forked helper must not
    reuse the parent's queue).
    """
    global _context, _context_pid
    with _lock:
        if _context is None or _context_pid != os.getpid():
            device = _pick_device(os.environ.get("VOLSERVE_CL_DEVICE", "").strip())
            context = cl.Context([device])
            _context = ComputeContext(context, device, cl.CommandQueue(context, device))
            _context_pid = os.getpid()
        return _context


def _all_devices() -> list[tuple[int, int, cl.Device]]:
    out = []
    try:
        platforms = cl.get_platforms()
    except cl.Error:
        # The ICD loader raises (PLATFORM_NOT_FOUND_KHR) rather than returning an empty list.
        platforms = []
    for pi, platform in enumerate(platforms):
        try:
            devices = platform.get_devices()
        except cl.Error:
            continue
        out.extend((pi, di, d) for di, d in enumerate(devices))
    return out


def _pick_device(choice: str) -> cl.Device:
    devices = _all_devices()
    if not devices:
        raise ComputeError("no OpenCL device found; install an ICD (e.g. pocl-opencl-icd) or a GPU driver")
    if not choice:
        gpus = [d for _, _, d in devices if d.type & cl.device_type.GPU]
        return gpus[0] if gpus else devices[0][2]
    listing = "; ".join(f"{pi}:{di} {d.platform.name.strip()} / {d.name.strip()}" for pi, di, d in devices)
    if ":" in choice and all(part.strip().isdigit() for part in choice.split(":", 1)):
        p, q = (int(part) for part in choice.split(":", 1))
        for pi, di, d in devices:
            if (pi, di) == (p, q):
                return d
    elif choice.isdigit():
        if int(choice) < len(devices):
            return devices[int(choice)][2]
    else:
        for _, _, d in devices:
            if choice.lower() in f"{d.platform.name} {d.name}".lower():
                return d
    raise ComputeError(f"VOLSERVE_CL_DEVICE={choice!r} matches no device; devices: {listing}")
