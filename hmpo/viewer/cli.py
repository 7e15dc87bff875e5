"""``hmpo view``: an augmented dataset's sequence, or one closed-loop task, in Rerun.

``hmpo view MANIFEST_DIR [--sequence S] [--frames A:B]`` records one sequence
(:mod:`hmpo.viewer.dataset_view`); ``hmpo view --plan-eval DIR --task N --config hmpo,baseline``
one task of a plan-eval run (:mod:`hmpo.viewer.episode_view`). Where it goes:

- ``--out FILE.rrd``: written headless (no display, no network; atomically), to open later
  with ``rerun FILE.rrd`` or at https://app.rerun.io;
- ``--serve``: Rerun's web viewer on this machine's localhost, its URL printed (forward both
  ports over ssh to look from elsewhere), until Ctrl-C;
- neither: the native Rerun viewer is spawned (it needs a display).
"""

from __future__ import annotations

import argparse
import socket
import sys
import time
import urllib.parse
from pathlib import Path

from hmpo.atomic import atomic_path
from hmpo.command import Interrupted, stop_on_signals

from .rerun_sdk import RerunMissing, import_rerun

APPLICATION_ID = "hmpo_view"


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="hmpo view", description=__doc__.splitlines()[0].split(": ", 1)[1]
    )
    p.add_argument("manifests", nargs="?", metavar="MANIFEST_DIR", help="an augmented dataset")
    p.add_argument("--sequence", default=None, help="which sequence (default: the first)")
    p.add_argument("--frames", default=None, metavar="A:B", help="frame indices A..B-1")
    p.add_argument("--data-root", default=None, help="raw dataset (default: the manifest's)")
    p.add_argument(
        "--detail", default="fine", choices=("low", "fine", "full"),
        help="meshes of the rendered overlays (the 3D view always shows the low-poly ones)",
    )  # fmt: skip
    p.add_argument("--plan-eval", default=None, metavar="DIR", help="a plan-eval output folder")
    p.add_argument("--task", type=int, default=0, help="with --plan-eval: the task number")
    p.add_argument(
        "--config", default="hmpo,baseline",
        help="with --plan-eval: comma-separated configurations on one timeline",
    )  # fmt: skip
    where = p.add_mutually_exclusive_group()
    where.add_argument("--out", default=None, metavar="FILE.rrd", help="write a recording file")
    where.add_argument("--serve", action="store_true", help="serve the web viewer on localhost")
    return p


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if (args.manifests is None) == (args.plan_eval is None):
        parser.error("give either MANIFEST_DIR or --plan-eval DIR")
    try:
        rr = import_rerun()
    except RerunMissing as missing:
        print(missing, file=sys.stderr)
        return 1
    from .dataset_view import dataset_blueprint, parse_frames, record_dataset
    from .episode_view import episode_blueprint, record_episodes

    if args.plan_eval is not None:
        configs = [c for c in args.config.split(",") if c]
        blueprint = episode_blueprint(rr)

        def record(rec):
            view = record_episodes(rr, rec, args.plan_eval, args.task, configs)
            return f"task {view.task} of {args.plan_eval}: {', '.join(view.configs)}"
    else:
        try:
            frames = parse_frames(args.frames)
        except ValueError as error:
            parser.error(str(error))
        blueprint = dataset_blueprint(rr)

        def record(rec):
            view = record_dataset(
                rr, rec, args.manifests, args.sequence, frames, args.data_root, args.detail
            )
            n = len(view.frame_indices)
            return (
                f"{view.sequence}: {n} frames ({view.frame_indices[0]}..{view.frame_indices[-1]})"
            )

    rec = rr.RecordingStream(APPLICATION_ID)
    # Only the data's own timelines (time, frame): when it was logged says nothing.
    rec.set_log_time_enabled(False)
    rec.set_log_tick_enabled(False)
    try:
        if args.out is not None:
            with atomic_path(args.out) as tmp:
                rec.save(tmp, default_blueprint=blueprint)
                what = record(rec)
                rec.flush()
                rec.disconnect()
            print(f"hmpo view: {what}; wrote {args.out} ({Path(args.out).stat().st_size} bytes)")
            return 0
        if args.serve:
            return _serve(rr, rec, blueprint, record)
        rec.spawn(default_blueprint=blueprint)
        print(f"hmpo view: {record(rec)}; sent to the Rerun viewer")
        rec.flush()
        return 0
    except (OSError, ValueError, KeyError) as error:
        print(f"hmpo view: {error}", file=sys.stderr)
        return 2


def web_viewer_url(web_port: int, grpc_uri: str) -> str:
    """The web viewer's address, opening the recording served at ``grpc_uri``."""
    return f"http://localhost:{web_port}/?url={urllib.parse.quote(grpc_uri, safe='')}"


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def _serve(rr, rec, blueprint, record) -> int:
    grpc_uri = rec.serve_grpc(grpc_port=0, default_blueprint=blueprint)
    web_port = _free_port()
    rr.serve_web_viewer(web_port=web_port, open_browser=False, connect_to=grpc_uri)
    grpc_port = urllib.parse.urlsplit(grpc_uri).port
    print(f"hmpo view: web viewer at {web_viewer_url(web_port, grpc_uri)}")
    print(f"hmpo view: from another machine: ssh -L {web_port}:localhost:{web_port} "
          f"-L {grpc_port}:localhost:{grpc_port} THIS_HOST")  # fmt: skip
    print(f"hmpo view: {record(rec)}; serving until Ctrl-C", flush=True)
    try:
        with stop_on_signals():  # Ctrl-C or SIGTERM: the way a server is meant to stop
            while True:
                time.sleep(1.0)
    except (KeyboardInterrupt, Interrupted):
        print("hmpo view: stopped")
        return 0
