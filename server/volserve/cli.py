"""The ``volserve`` command: serve, render, bench."""

from __future__ import annotations

import argparse
import json
import logging
import os
import re
import stat
import sys
from pathlib import Path

#: C0/C1 control characters and the Unicode line/paragraph separators: what can end or fake a log line.
_CONTROL = re.compile(r"[\x00-\x1f\x7f-\x9f\u2028\u2029]")


#: The conversion letter of each %-placeholder that takes an argument (``%%`` takes none).
_CONVERSION = re.compile(r"%(?:\([^)]*\))?[-#0 +]*(?:\*|\d+)?(?:\.(?:\*|\d+))?[hlL]?([diouxXeEfFgGcrsa])")


def _escape_control(text: str) -> str:
    return _CONTROL.sub(lambda m: m.group().encode("unicode_escape").decode("ascii"), text)


class SafeFormatter(logging.Formatter):
    """Escapes control characters (newlines first) in a record's arguments before formatting.

    Arguments carry what clients send (``server.hello``'s ``client``, paths, peers); a
    newline in one would start a forged log line. The format strings are ours and stay
    as written; tracebacks (``exc_info``) are formatted by logging after this, untouched.
    """

    def format(self, record: logging.LogRecord) -> str:
        if record.args:
            args = record.args if isinstance(record.args, tuple) else (record.args,)
            # %r and %a escape control characters themselves; escaping first would double the backslashes.
            kinds = _CONVERSION.findall(record.msg) if isinstance(record.msg, str) and isinstance(record.args, tuple) else []
            escaped = tuple(a if i < len(kinds) and kinds[i] in "ra" else
                            _escape_control(a) if isinstance(a, str) else
                            (_escape_control(str(a)) if isinstance(a, BaseException) else a) for i, a in enumerate(args))
            record = logging.makeLogRecord({**record.__dict__, "args": escaped if isinstance(record.args, tuple)
                                            else escaped[0]})
        elif isinstance(record.msg, str) and _CONTROL.search(record.msg.rstrip("\n")):
            # A message logged without arguments may itself hold client text (f-strings).
            record = logging.makeLogRecord({**record.__dict__, "msg": _escape_control(record.msg)})
        return super().format(record)


def read_token(args: argparse.Namespace) -> str | None:
    """The websocket token from ``--token-file`` (or ``$VOLSERVE_TOKEN_FILE``), ``$VOLSERVE_TOKEN`` or ``--token``.

    The file and the environment keep the secret out of the process list (``ps`` shows
    every argument to every user of the machine); ``--token`` still works, with a warning.
    """
    log = logging.getLogger("volserve.cli")
    sources = [n for n, v in (("--token", args.token), ("--token-file", args.token_file)) if v]
    if len(sources) > 1:
        raise SystemExit("volserve serve: give --token or --token-file, not both")
    if args.token_file:
        path = Path(args.token_file)
        try:
            mode = path.stat().st_mode
            token = path.read_text().strip()
        except OSError as e:
            raise SystemExit(f"volserve serve: cannot read --token-file {path}: {e.strerror or e}") from None
        if not token:
            raise SystemExit(f"volserve serve: --token-file {path} is empty")
        if mode & (stat.S_IRWXG | stat.S_IRWXO):
            log.warning("token file %s is readable by other users (mode %o); chmod 600 it", path, mode & 0o777)
        return token
    if args.token:
        log.warning("--token is visible to every user in the process list; use --token-file or VOLSERVE_TOKEN")
        return args.token
    return os.environ.get("VOLSERVE_TOKEN") or None


def _json_arg(text: str | None):
    """A JSON object given inline, as @file, or as a file path."""
    if text is None:
        return None
    if text.startswith("@"):
        text = Path(text[1:]).read_text()
    elif Path(text).is_file():
        text = Path(text).read_text()
    return json.loads(text)


def volume_from_arg(arg: str):
    """``PATH`` or ``synthetic:KIND[:SIZE]`` → Volume."""
    if arg.startswith("synthetic:"):
        from .volume.synthetic import make_synthetic
        parts = arg.split(":")
        spec = {"kind": parts[1]}
        if len(parts) > 2:
            spec["size"] = int(parts[2])
        return make_synthetic(spec)
    from .volume.readers import open_volume
    return open_volume(Path(arg))


def _size(text: str) -> tuple[int, int]:
    w, _, h = text.lower().partition("x")
    return int(w), int(h or w)


def cmd_render(args: argparse.Namespace) -> int:
    from .render.camera import Camera, view_camera
    from .render.encode import write_image
    from .render.renderer import Renderer
    from .render.scene import Scene

    vol = volume_from_arg(args.volume)
    w, h = _size(args.size)
    cam = view_camera(vol.extent, vol.direction, projection="orthographic" if args.ortho else "perspective")
    parts: dict = {"render": {}}
    cam_json = _json_arg(args.camera)
    if cam_json:
        cam = cam.merged(cam_json)
    if args.azimuth or args.elevation:
        cam = cam.orbit(args.azimuth, args.elevation)
    if args.tf:
        parts["tf"] = {"preset": args.tf} if not (args.tf.startswith(("{", "@")) or Path(args.tf).is_file()) \
            else _json_arg(args.tf)
    for key in ("compositing", "step"):
        if getattr(args, key) is not None:
            parts["render"][key] = getattr(args, key)
    if args.shading:
        parts["render"]["shading"] = True
    if "tf" not in parts:
        from .tf.auto import auto_tf
        parts["tf"] = auto_tf(vol)
    if "tf" in parts and "preset" in parts["tf"]:
        from .tf.presets import preset_for
        preset = preset_for(parts["tf"]["preset"])
        parts["render"] = {**preset.render, **parts["render"]}
    scene = Scene.from_json(parts, default_camera=cam)
    img = Renderer().render(scene, vol, w, h)
    write_image(Path(args.output), img)
    print(f"{args.output}: {w}x{h} {vol.name} {vol.dims} {scene.render.compositing} step {scene.render.step}")
    return 0


def cmd_serve(args: argparse.Namespace) -> int:
    handler = logging.StreamHandler()
    handler.setFormatter(SafeFormatter("%(asctime)s %(levelname)s %(name)s: %(message)s"))
    logging.basicConfig(level=os.environ.get("VOLSERVE_LOG", "INFO"), handlers=[handler])
    if args.keyfile and not args.certfile:
        raise SystemExit("volserve serve: --keyfile needs --certfile")
    origins = list(args.allow_origin or [])
    origins += [o for o in os.environ.get("VOLSERVE_ALLOW_ORIGINS", "").replace(",", " ").split() if o]
    from .net.gateway import run_server
    return run_server(host=args.host, port=args.port, data_dir=Path(args.data_dir) if args.data_dir else None,
                      state_dir=Path(args.state_dir), token=read_token(args), config=args.config,
                      limit_overrides=args.limit or (), allow_origins=origins,
                      certfile=args.certfile, keyfile=args.keyfile,
                      **({"engine_factory": args.engine} if args.engine else {})) or 0


def cmd_bench(args: argparse.Namespace) -> int:
    if args.what == "render":
        from .bench.render import main as bench_render
        return bench_render(args)
    if args.what == "light":
        from .bench.light import main as bench_light
        return bench_light(args)
    if args.what == "shading":
        from .bench.shading import main as bench_shading
        return bench_shading(args)
    if args.what == "splat":
        from .bench.splat import main as bench_splat
        return bench_splat(args)
    if args.what == "search":
        from .bench.search import main as bench_search
        return bench_search(args)
    if args.what in ("soak", "fuzz", "faults"):   # the robustness suite (issue 12)
        import importlib
        return importlib.import_module(f".bench.{args.what}", __package__).main(args)
    from .bench.serve import main as bench_serve
    return bench_serve(args)


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="volserve", description=__doc__)
    sub = p.add_subparsers(dest="command", required=True)

    s = sub.add_parser("serve", help="run the websocket render server")
    s.add_argument("--host", default="127.0.0.1")
    s.add_argument("--port", type=int, default=8765)
    s.add_argument("--data-dir", default=os.environ.get("VOLSERVE_DATA_DIR"))
    s.add_argument("--state-dir", default=os.environ.get("VOLSERVE_STATE_DIR", "state"))
    s.add_argument("--token", default=None,
                   help="websocket token; visible in the process list: prefer --token-file or $VOLSERVE_TOKEN")
    s.add_argument("--token-file", default=os.environ.get("VOLSERVE_TOKEN_FILE"), metavar="FILE",
                   help="read the token from FILE (mode 600; default $VOLSERVE_TOKEN_FILE)")
    s.add_argument("--allow-origin", action="append", metavar="ORIGIN",
                   help="also let pages from ORIGIN (https://host[:port]) open the websocket (repeatable; "
                        "$VOLSERVE_ALLOW_ORIGINS adds a comma-separated list)")
    s.add_argument("--certfile", default=os.environ.get("VOLSERVE_CERTFILE"), metavar="PEM",
                   help="serve https/wss with this certificate chain")
    s.add_argument("--keyfile", default=os.environ.get("VOLSERVE_KEYFILE"), metavar="PEM",
                   help="private key for --certfile (if not inside it)")
    s.add_argument("--config", default=None, help="TOML/JSON file overriding limits (deploy/CONFIG.md)")
    s.add_argument("--engine", default=None, metavar="MODULE:CLASS",
                   help="render engine the worker runs (default: the GL engine; tests use fake_engine:FakeEngine)")
    s.add_argument("--limit", action="append", metavar="NAME=VALUE", help="override one limit (repeatable)")
    s.set_defaults(fn=cmd_serve)

    r = sub.add_parser("render", help="render one image without a server")
    r.add_argument("volume", help="dataset path or synthetic:KIND[:SIZE]")
    r.add_argument("-o", "--output", required=True, help="image file (.png .jpg .exr)")
    r.add_argument("--size", default="512x512")
    r.add_argument("--camera", help="camera JSON (inline, @file or path), merged over the framing camera")
    r.add_argument("--azimuth", type=float, default=0.0)
    r.add_argument("--elevation", type=float, default=0.0)
    r.add_argument("--ortho", action="store_true")
    r.add_argument("--tf", help="preset name, TF JSON inline, @file or path")
    from .render.options import COMPOSITING
    r.add_argument("--compositing", choices=list(COMPOSITING))
    r.add_argument("--step", type=float)
    r.add_argument("--shading", action="store_true")
    r.set_defaults(fn=cmd_render)

    b = sub.add_parser("bench", help="benchmarks: speed against error")
    b.add_argument("what", choices=["render", "shading", "serve", "light", "splat", "search", "soak", "fuzz", "faults"])
    b.add_argument("--json", action="store_true", help="JSON Lines output")
    b.add_argument("--dataset", action="append", help="path or synthetic:KIND[:SIZE] (repeatable)")
    b.add_argument("--sizes", default="256,512")
    b.add_argument("--steps", default="0.5,1,2")
    b.add_argument("--compositing", default="extinction", help="comma-separated forms, e.g. extinction,alpha_first_order")
    b.add_argument("--renderer", default="raycast", help="comma-separated renderers, e.g. raycast,slicing (bench render)")
    b.add_argument("--repeat", type=int, default=5)
    b.add_argument("--ref-pixels", type=int, default=2048, help="pixels sampled for the float64 reference")
    b.add_argument("--no-vtk", action="store_true")
    b.add_argument("--pareto", action="store_true", help="bench render: time against covered-pixel error, "
                   "our settings swept against VTK's sample distances (bench/pareto.py)")
    b.add_argument("--plot", default=None, help="bench render --pareto: write the frontier plot (PNG) here")
    b.add_argument("--clients", type=int, default=4)
    b.add_argument("--seconds", type=float, default=10.0)
    b.add_argument("--url", default=None, help="bench serve: an existing server (else one is started)")
    b.add_argument("--frames", type=int, default=125, help="bench splat: frames of the rotation (thesis Table 5.2)")
    b.add_argument("--size", type=int, default=512, help="bench splat: frame edge in pixels")
    b.add_argument("--elevation", type=float, default=20.0, help="bench splat: rotation elevation (degrees)")
    b.add_argument("--step", type=float, default=1.0, help="bench splat: render.step of every renderer")
    b.add_argument("--ert", type=float, default=0.002, help="bench splat: render.ert (termination, culling)")
    b.add_argument("--shading", action="store_true", help="bench splat: shaded samples")
    b.add_argument("--parts", default=None, help="bench light: comma-separated sat,terms,frames,frame_error "
                   "(default all; pair on request); "
                   "bench search: rate,searches,accuracy,phantoms")
    b.add_argument("--sat-sizes", default=None, help="bench light: SAT grid edges (default 64,128,192,256,512)")
    b.add_argument("--points", type=int, default=400, help="bench light: cache points compared with the dense reference")
    b.add_argument("--frame-size", type=int, default=256, help="bench light: frame edge in pixels")
    b.add_argument("--scenario", default=None, help="bench serve: comma-separated orbit,drag,fair,stages,job "
                   "(default orbit,drag,fair)")
    b.add_argument("--job-params", default=None, metavar="JSON", help="bench serve job: jobs.submit fields over "
                   "the server's defaults, e.g. '{\"resolution\": 32}'")
    b.add_argument("--server-limit", action="append", metavar="NAME=VALUE", help="bench serve: a --limit of the "
                   "embedded server (repeatable), e.g. frame_time_target_ms=10000 (interactive frames at the scene's "
                   "own quality)")
    b.add_argument("--still-size", type=int, default=2048, help="bench serve fair: edge of the looping stills")
    b.add_argument("--minutes", type=float, default=1.0, help="bench soak: how long the mixed clients run")
    b.add_argument("--messages", type=int, default=1000, help="bench fuzz: messages to send")
    b.add_argument("--seed", type=int, default=0, help="bench fuzz/soak: the random seed")
    b.add_argument("--engine", default=None, help="bench fuzz/soak/faults/serve: MODULE:CLASS or gl (the GL engine)")
    b.add_argument("--repeat-faults", type=int, default=20, help="bench faults: kills per situation")
    b.set_defaults(fn=cmd_bench)
    from .cli_search import add_commands
    add_commands(sub)                      # volserve search, volserve jobs
    return p


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    return int(args.fn(args) or 0)


if __name__ == "__main__":
    sys.exit(main())
