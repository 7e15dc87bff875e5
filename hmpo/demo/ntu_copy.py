"""The demo written again as NTU RGB+D clips, so that the demo runs the real NTU reader.

``hmpo demo-ntu`` converts every demo sequence (its skeletons, colour frames into an AVI,
masked depth PNGs) with :func:`hmpo.loaders.formats.ntu_writer.convert_clips` into
``data/demo_ntu``: sequence ``k`` becomes clip ``S001C001P<k+1>R001A<a>``, performers 1, 2, ...
so that the cross-subject split has both sides. The action ids of the names are NTU's and say
nothing about the demo's activities (a format check, not a dataset). The copy is skipped when
it was written from the same demo build by the same code (``hmpo_demo_ntu.json``); it is
written into a temporary folder and moved into place when complete.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import shutil
import time
from pathlib import Path

from hmpo.atomic import atomic_write_text

MARKER = "hmpo_demo_ntu.json"
CODE_VERSION = 1
# Actions the clip names cycle through (NTU's daily actions 1-9: drink water ... throw).
ACTIONS = 9


def clip_names(sequences: list[str]) -> dict[str, str]:
    """Demo sequence -> NTU clip name: performer k + 1, actions cycling through 1-9."""
    return {s: f"S001C001P{k + 1:03d}R001A{k % ACTIONS + 1:03d}" for k, s in enumerate(sequences)}


def _parameters(demo_root: Path) -> dict:
    from hmpo.demo.build import MARKER as DEMO_MARKER

    marker = Path(demo_root) / DEMO_MARKER
    if not marker.is_file():
        raise FileNotFoundError(
            f"{demo_root} is not a finished demo build (no {DEMO_MARKER}): run hmpo demo-data"
        )
    build = marker.read_bytes()
    return {"code_version": CODE_VERSION, "demo_build_sha256": hashlib.sha256(build).hexdigest()}


def build_ntu_copy(demo_root: Path, out: Path, force: bool = False) -> bool:
    """Write the NTU copy of the demo at ``demo_root`` into ``out``; False when it was up to
    date already."""
    from hmpo.loaders import get_reader
    from hmpo.loaders.formats.ntu_writer import convert_clips
    from hmpo.loaders.formats.video import video_available

    demo_root, out = Path(demo_root), Path(out)

    parameters = _parameters(demo_root) | {"video": video_available()}
    try:
        if not force and json.loads((out / MARKER).read_text()) == parameters:
            return False
    except (OSError, ValueError):
        pass
    reader = get_reader("demo", demo_root)
    tmp = out.with_name(out.name + ".partial")
    shutil.rmtree(tmp, ignore_errors=True)
    # Without PyAV (the video extra) the clips have no AVI: skeletons and depth only.
    convert_clips(reader, clip_names(reader.sequence_names()), tmp, images=video_available())
    atomic_write_text(tmp / MARKER, json.dumps(parameters, indent=2, sort_keys=True) + "\n")
    if out.exists():
        shutil.rmtree(out)
    tmp.rename(out)
    return True


def main(argv: list[str] | None = None) -> int:
    """``hmpo demo-ntu``: the demo dataset as NTU RGB+D clips."""
    parser = argparse.ArgumentParser(prog="hmpo demo-ntu", description=__doc__.splitlines()[0])
    parser.add_argument("--root", type=Path, default=Path("data/demo"), help="the demo dataset")
    parser.add_argument("--out", type=Path, default=Path("data/demo_ntu"))
    parser.add_argument("--force", action="store_true", help="rewrite even if up to date")
    args = parser.parse_args(argv)
    start = time.perf_counter()
    try:
        written = build_ntu_copy(args.root, args.out, args.force)
    except FileNotFoundError as e:
        print(f"demo-ntu: {e}")
        return 2
    if written:
        print(f"demo-ntu: wrote {args.out} in {time.perf_counter() - start:.1f} s")
    else:
        print(f"demo-ntu: {args.out} is up to date")
    return 0
