"""The thin client: ``pip install ./client`` into a fresh virtual environment, against the real server.

The slow test builds a venv in the test's tmp dir (pip's cache too: nothing is kept outside
it), installs only ``./client`` (websockets + numpy from PyPI), checks that the server's stack
is not there, and runs tests/thin_client_checks.py in it against ``volserve serve`` started
from the repository's venv: connect, render raw and PNG, subscribe to frames. Then it adds
the ``[images]`` extra and compares what the thin client decoded (Pillow) with the full
stack's own frames and decoder (OpenImageIO). The fast tests check the import graph and the
method table without a venv.
"""

from __future__ import annotations

import asyncio
import json
import os
import shutil
import socket
import subprocess
import sys
import time
import urllib.error
import urllib.request
from pathlib import Path

import numpy as np
import pytest

from conftest import ROOT

TOKEN = "thin-secret"
CHECKS = Path(__file__).with_name("thin_client_checks.py")
W, H = 48, 32                          # as in thin_client_checks.py
SCENE = {"render": {"jitter": False}}


# -- fast: no venv, no server ---------------------------------------------------------------

def test_imports_pull_in_nothing_of_the_server() -> None:
    """volserve_proto imports only the standard library; volserve_client adds websockets and numpy."""
    code = (
        "import sys\n"
        "import volserve_proto, volserve_proto.errors, volserve_proto.framing, volserve_proto.jsonrpc\n"
        "import volserve_proto.schemas, volserve_proto.validation\n"
        "proto = sorted(m for m in ('numpy', 'jsonschema', 'referencing', 'websockets') if m in sys.modules)\n"
        "import volserve_client, volserve_client.viewer\n"
        "heavy = sorted(m for m in sys.modules if m.split('.')[0] in\n"
        "               ('volserve', 'moderngl', 'pyopencl', 'OpenImageIO', 'jsonschema', 'PIL'))\n"
        "print(proto, heavy)\n")
    env = {**os.environ, "PYTHONPATH": str(ROOT / "client")}
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "[] []"


def test_server_modules_reexport_the_shared_classes() -> None:
    import volserve_proto.errors as pe
    import volserve_proto.framing as pf
    import volserve_proto.jsonrpc as pj
    from volserve.net import errors, framing, protocol

    assert errors.UnknownId is pe.UnknownId and errors.from_wire is pe.from_wire
    assert framing.unpack_binary is pf.unpack_binary
    assert protocol.loads is pj.loads and protocol.dumps is pj.dumps


# -- slow: a fresh venv and the real server ------------------------------------------------

def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _healthy(port: int) -> bool:
    try:
        with urllib.request.urlopen(f"http://127.0.0.1:{port}/healthz", timeout=2) as r:
            return bool(json.loads(r.read()).get("worker_alive"))
    except (OSError, urllib.error.HTTPError, ValueError):
        return False


def _thin_env(tmp: Path) -> dict[str, str]:
    """An environment that sees nothing of the repository: no PYTHONPATH, no user site, pip cache in tmp."""
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "PYTHONHOME", "VIRTUAL_ENV")}
    env.update(PYTHONNOUSERSITE="1", PIP_CACHE_DIR=str(tmp / "pip-cache"), XDG_CACHE_HOME=str(tmp / "cache"),
               PIP_DISABLE_PIP_VERSION_CHECK="1", PIP_NO_INPUT="1")
    return env


def _site_bytes(venv: Path) -> int:
    return sum(f.stat().st_size for f in venv.glob("lib/python*/site-packages/**/*") if f.is_file())


@pytest.fixture(scope="module")
def thin(tmp_path_factory: pytest.TempPathFactory) -> dict:
    """A venv with only ./client installed (copied first, so the build writes nothing into the checkout)."""
    tmp = tmp_path_factory.mktemp("thin")
    src = tmp / "client"
    shutil.copytree(ROOT / "client", src, ignore=shutil.ignore_patterns("web", "__pycache__", "*.egg-info",
                                                                        "build", "dist"))
    env = _thin_env(tmp)
    venv = tmp / "venv"
    t0 = time.monotonic()
    subprocess.run([sys.executable, "-m", "venv", str(venv)], check=True, env=env, timeout=300)
    python = venv / "bin" / "python"
    before = _site_bytes(venv)
    pip = subprocess.run([str(python), "-m", "pip", "install", "-q", "./client"], cwd=tmp, env=env,
                         capture_output=True, text=True, timeout=600)
    assert pip.returncode == 0, f"pip install ./client failed (is PyPI reachable?):\n{pip.stdout}\n{pip.stderr}"
    seconds = time.monotonic() - t0
    listed = subprocess.run([str(python), "-m", "pip", "list", "--format=json"], env=env, capture_output=True,
                            text=True, check=True, timeout=120)
    info = {"tmp": tmp, "env": env, "python": python, "seconds": seconds,
            "added_bytes": _site_bytes(venv) - before,
            "distributions": sorted(d["name"].lower() for d in json.loads(listed.stdout))}
    print(f"\nthin install: {seconds:.1f} s (venv + pip install ./client), "
          f"{info['added_bytes'] / 2**20:.1f} MiB added to site-packages: {info['distributions']}")
    return info


@pytest.fixture(scope="module")
def server(tmp_path_factory: pytest.TempPathFactory):
    """``volserve serve`` from the repository's venv, with an empty data dir (synthetic volumes only)."""
    tmp = tmp_path_factory.mktemp("thin-server")
    (tmp / "data").mkdir()
    port = _free_port()
    log = (tmp / "server.log").open("wb")
    # XDG_CACHE_HOME: Mesa's shader cache and PoCL's kernel cache stay in tmp as well.
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(ROOT / "server"), str(ROOT / "client")]),
           "XDG_CACHE_HOME": str(tmp / "cache")}
    proc = subprocess.Popen([sys.executable, "-m", "volserve", "serve", "--host", "127.0.0.1", "--port", str(port),
                             "--data-dir", str(tmp / "data"), "--state-dir", str(tmp / "state"), "--token", TOKEN],
                            cwd=tmp, env=env, stdout=log, stderr=subprocess.STDOUT)
    try:
        deadline = time.monotonic() + 90
        while not _healthy(port):
            if proc.poll() is not None or time.monotonic() > deadline:
                pytest.fail(f"server not healthy:\n{(tmp / 'server.log').read_text()[-3000:]}")
            time.sleep(0.2)
        yield f"ws://127.0.0.1:{port}/ws"
    finally:
        proc.terminate()
        try:
            proc.wait(15)
        except subprocess.TimeoutExpired:
            proc.kill()
        log.close()


def _run_checks(thin: dict, url: str, mode: str) -> tuple[dict, Path]:
    out = thin["tmp"] / f"out-{mode}"
    r = subprocess.run([str(thin["python"]), "-I", str(CHECKS), url, TOKEN, str(out), mode], cwd=thin["tmp"],
                       env=thin["env"], capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, f"thin_client_checks.py {mode} failed:\n{r.stdout}\n{r.stderr}"
    return json.loads(r.stdout.strip().splitlines()[-1]), out


def _reference_raw(url: str) -> np.ndarray:
    """The same scene rendered through the full dev-venv client (validation on)."""
    from volserve_client import AsyncClient

    async def go() -> np.ndarray:
        async with AsyncClient.connect(url, token=TOKEN) as c:
            assert c.validate, "the dev venv has jsonschema and proto/: the client validates there"
            vol = await c.open_volume(synthetic={"kind": "sphere", "size": 32})
            scene = await c.create_scene(vol, **SCENE)
            return (await c.render(scene, W, H, format="raw")).array()
    return asyncio.run(asyncio.wait_for(go(), 120))


def _srgb8(linear: np.ndarray) -> np.ndarray:
    """IEC 61966-2-1 encoding to bytes, float64 (independent of the server's lookup table)."""
    x = np.clip(linear.astype(np.float64), 0, 1)
    return np.round(255 * np.where(x <= 0.0031308, 12.92 * x, 1.055 * x ** (1 / 2.4) - 0.055))


@pytest.mark.slow
@pytest.mark.e2e
@pytest.mark.timeout(1200)
def test_thin_install_renders_and_streams(thin: dict, server: str) -> None:
    # 1. the install holds the client and its two dependencies, nothing of the server
    assert set(thin["distributions"]) <= {"volserve-client", "websockets", "numpy", "pip", "setuptools"}, \
        thin["distributions"]
    assert {"volserve-client", "websockets", "numpy"} <= set(thin["distributions"])

    # 2. in the thin venv: connect, render raw and PNG, a server error, a frame stream
    rep, out = _run_checks(thin, server, "base")
    assert all(rep["absent"].values()), f"importable in the thin venv: {rep['absent']}"
    assert rep["modules"] == []
    assert rep["validate"] is False, "no jsonschema there: params are left to the server"
    assert rep["protocol"] == "1.0" and "raycast" in rep["renderers"]
    assert "volserve-client[images]" in rep["png_without_pillow"]
    assert rep["invalid_path"] == "/params/camera/fov"
    s = rep["stream"]
    assert s["subscription"] and s["closed"] and s["shape"] == [32, 32, 4]
    assert s["last_version"] >= s["update_version"] > s["first_version"] and s["changed"]
    assert rep["sync_shape"] == [6, 8, 4]

    # 3. its raw frame is bit for bit the full stack's frame of the same scene
    raw = np.frombuffer((out / "raw.f4").read_bytes(), "<f4").reshape(H, W, 4)
    ref = _reference_raw(server)
    assert ref[..., 3].max() > 0.2 and ref[0, 0, 3] == 0, "a sphere in the middle, empty corners"
    np.testing.assert_array_equal(raw, ref)

    # 4. with the [images] extra: Pillow decodes PNG and JPEG as OpenImageIO does
    pip = subprocess.run([str(thin["python"]), "-m", "pip", "install", "-q", "./client[images]"], cwd=thin["tmp"],
                         env=thin["env"], capture_output=True, text=True, timeout=600)
    assert pip.returncode == 0, pip.stderr
    rep, out = _run_checks(thin, server, "images")
    assert rep["pillow"] and all(rep["absent"].values())
    assert rep["png"] == [H, W, 4] and rep["jpeg"] == [H, W, 3]
    from volserve.render.encode import decode_image
    png = np.load(out / "png.npy")
    np.testing.assert_array_equal(png, decode_image((out / "png.bin").read_bytes()))
    jpeg = np.load(out / "jpeg.npy")
    assert np.abs(jpeg - decode_image((out / "jpeg.bin").read_bytes())).max() <= 1 / 255 + 1e-6
    # PNG: straight alpha, sRGB bytes of the raw frame's rgb / alpha (within the 8-bit rounding)
    a = ref[..., 3:4]
    covered = a[..., 0] > 0
    straight = np.where(a > 0, ref[..., :3] / np.where(a > 0, a, 1), 0)
    assert np.abs(png[..., 3] * 255 - np.round(a[..., 0] * 255)).max() <= 1
    assert np.abs(png[..., :3][covered] * 255 - _srgb8(straight)[covered]).max() <= 1
    # JPEG: the premultiplied colour over black, sRGB, lossy at quality 95
    assert np.abs(jpeg * 255 - _srgb8(ref[..., :3])).mean() < 2.0
