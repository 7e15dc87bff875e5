"""Build the embedded demo dataset: ``hmpo demo-data`` and :func:`build_demo_dataset`.

The result is a Watch-n-Patch dataset (one scene, ``office``) written through
:class:`hmpo.loaders.formats.watchnpatch.WatchNPatchWriter` at a reduced
resolution, with the cameras in ``hmpo_cameras.json``; read it back with
``hmpo.loaders.get_reader("demo", root)``. Each sequence is one person (a
DeepMimic humanoid dressed as capsules) going about the room for ``seconds``
at ``fps``: walking between places and doing activities at them, about half
of the time across the table from the robot and within the Fetch arm's reach,
the rest far from the camera, seen whole (:mod:`hmpo.demo.choreography`);
frame labels name the activities. Every joint is recorded in every frame,
with Kinect-sized tracking noise (:mod:`hmpo.demo.sensor`); those outside
the depth camera's image (the legs at close range) or behind the furniture
(the far person's feet behind the near table) are written as inferred
(tracking state 1), as the Kinect reports them, the others as tracked.

Builds are deterministic: sequence ``i`` draws from
``numpy.random.default_rng([seed, i])`` whatever the number of ``workers``, so
two builds with the same parameters give byte-identical files. A build is
written into a temporary folder beside ``root`` and moved into place at the
end, and ``hmpo_demo.json`` (the parameters and a hash of the code that
produced the files) marks it complete: a later call with the same parameters
and code returns at once.

Each worker process renders whole sequences with its own pybullet clients.
Where the time goes, for one 300-frame sequence at ``scale=0.25`` (480x270
colour, 128x106 depth) on one core, about 6 s in all (measured 2026-12-17):
rendering 3.5-5.5 s (TinyRenderer draws only the person and the item, in a
window around them, over the room drawn once; the person at the table fills
much of the image), planning the take and its forward kinematics 0.7-1.2 s,
writing the rest (``body.mat``, SciPy writing 1800 MATLAB structs, most of it;
JPEG and compressed depth MAT files).
"""

from __future__ import annotations

import argparse
import hashlib
import json
import multiprocessing
import os
import shutil
import sys
import tempfile
import time
from importlib import metadata
from pathlib import Path

import numpy as np

from hmpo.atomic import atomic_write_text
from hmpo.loaders.sequence import INFERRED, TRACKED, Sequence
from hmpo.skeletons import KINECT_V2

SCENE = "office"
MARKER = "hmpo_demo.json"
FORMAT_VERSION = 3  # 2: the near stage, inferred joints; 3: activities at places, Kinect noise
DEFAULT_ROOT = Path("data/demo")


def sequence_name(index: int) -> str:
    """Watch-n-Patch style folder name of sequence ``index`` (0-based): data_00-00-01, ..."""
    seconds = index + 1
    return f"data_{seconds // 3600:02d}-{seconds // 60 % 60:02d}-{seconds % 60:02d}"


def split_test_names(n_sequences: int) -> list[str]:
    """The last fifth of the sequences (at least one when there are two or more)."""
    n_test = max(1, n_sequences // 5) if n_sequences >= 2 else 0
    return [sequence_name(i) for i in range(n_sequences - n_test, n_sequences)]


def code_version() -> str:
    """Hash of everything that decides the bytes written: this package, the writer, libraries."""
    from hmpo.loaders.formats import common, watchnpatch, watchnpatch_body, writer

    h = hashlib.sha256()
    files = sorted(Path(__file__).parent.glob("*.py"))
    files += [
        Path(m.__file__)
        for m in (
            common,
            watchnpatch,
            watchnpatch_body,
            writer,
        )
    ]
    files.append(Path(__file__).parents[1] / "camera.py")
    for path in files:
        h.update(path.name.encode() + b"\0" + path.read_bytes() + b"\0")
    for package in ("pybullet", "opencv-python-headless", "numpy", "scipy"):
        try:
            h.update(f"{package}={metadata.version(package)}\0".encode())
        except metadata.PackageNotFoundError:
            h.update(f"{package}=?\0".encode())
    return h.hexdigest()[:16]


def build_parameters(n_sequences: int, seconds: float, fps: float, scale: float, seed: int) -> dict:
    """What ``hmpo_demo.json`` records: everything the files depend on, nothing they do not."""
    return {
        "format": FORMAT_VERSION,
        "scene": SCENE,
        "n_sequences": int(n_sequences),
        "seconds": float(seconds),
        "fps": float(fps),
        "scale": float(scale),
        "seed": int(seed),
        "code": code_version(),
    }


def is_complete(root: Path, parameters: dict) -> bool:
    """Whether ``root`` holds a finished build made with exactly these parameters and code."""
    try:
        return json.loads((Path(root) / MARKER).read_text()) == parameters
    except (OSError, ValueError):
        return False


# --------------------------------------------------------------------- one sequence

_WORKER: dict = {}  # per process: the pybullet clients, reused across sequences


def _worker_state(fps: float, scale: float):
    key = (fps, scale)
    if key not in _WORKER:
        from hmpo.demo.choreography import ClipLibrary
        from hmpo.demo.mocap import HumanoidFK
        from hmpo.demo.render import SceneRenderer

        fk = HumanoidFK()
        _WORKER[key] = (fk, ClipLibrary(fk, fps), SceneRenderer(scale))
    return _WORKER[key]


def generate_sequence(
    index: int,
    n_frames: int,
    fps: float,
    scale: float,
    seed: int,
    root: Path | None = None,
    n_sequences: int = 1,
) -> Sequence:
    """Plan and, when ``root`` is given, render and write sequence ``index``; return its Sequence.

    Without ``root`` nothing is rendered: the skeletons and labels alone, as
    the build writes them. ``n_sequences`` (of the whole build) decides the split.
    """
    from hmpo.camera import KINECT_V2_DEPTH_TO_COLOUR
    from hmpo.demo import scene
    from hmpo.demo.choreography import plan_take
    from hmpo.demo.render import Appearance
    from hmpo.demo.retarget import kinect_joints
    from hmpo.demo.sensor import tracking_noise

    fk, library, renderer = _worker_state(fps, scale)
    take = plan_take(library, np.random.default_rng([seed, index]), n_frames)
    link_pos, link_quat = fk.link_frames(take.pose)
    joints = kinect_joints(link_pos, link_quat)
    # The Kinect tracks from the depth image and reports the joints outside it, or behind
    # the furniture (the near table hides the far person's feet), as inferred.
    depth_eye = scene.world_from_depth(KINECT_V2_DEPTH_TO_COLOUR)[:3, 3]
    seen = scene.in_image(joints, "depth") & ~scene.hidden_by_furniture(joints, depth_eye)
    tracking = np.where(seen, TRACKED, INFERRED).astype(np.int8)
    noisy = tracking_noise(joints, tracking, np.random.default_rng([seed, index, 2]))
    skeleton = scene.to_colour_optical(noisy)
    name = sequence_name(index)
    frames = np.arange(1, n_frames + 1, dtype=np.int64)
    sequence = Sequence(
        dataset="demo",
        name=f"{SCENE}/{name}",
        joint_set=KINECT_V2.name,
        frame_numbers=frames,
        timestamps=(frames - 1) / fps,
        colour_paths=[f"{SCENE}/{name}/rgbjpg/{f:04d}.jpg" for f in frames],
        depth_paths=[f"{SCENE}/{name}/depth/{f:04d}.mat" for f in frames],
        skeleton=skeleton,
        tracking=tracking,
        labels=list(take.labels),
        notes={"plan_attempts": take.attempts, **take.notes},
    )
    if root is not None:
        from hmpo.demo.choreography import CLIPS
        from hmpo.loaders.formats.watchnpatch import WatchNPatchWriter

        renderer.person.set_appearance(Appearance.random(np.random.default_rng([seed, index, 1])))
        frames_rgbd = [
            renderer.render(link_pos[t], link_quat[t], take.item[t]) for t in range(n_frames)
        ]
        writer = WatchNPatchWriter(Path(root), renderer.colour_camera, renderer.depth_camera)
        writer.write_sequence(
            SCENE, name, sequence, (c for c, _ in frames_rgbd), (d for _, d in frames_rgbd)
        )
        # Every worker finishes its own sequences: gnd.mat is per sequence, and the
        # shared files (class names, split, cameras) come out the same bytes each
        # time, each written atomically. No second pass over body.mat in the parent.
        writer.finish({SCENE: list(CLIPS)}, {SCENE: split_test_names(n_sequences)})
    return sequence


def _job(args: tuple) -> int:
    generate_sequence(*args)
    return args[0]


# -------------------------------------------------------------------------- the build


def build_demo_dataset(
    root: Path,
    n_sequences: int = 10,
    seconds: float = 60.0,
    fps: float = 5.0,
    scale: float = 0.25,
    seed: int = 0,
    workers: int = 2,
    progress: bool = True,
    force: bool = False,
) -> Path:
    """Build the demo dataset at ``root`` (skipped if already built alike) and return ``root``.

    ``force`` rebuilds even a complete build. A ``root`` that exists, is not
    empty and is not a demo build is left alone (FileExistsError). With
    ``workers`` > 1 the sequences are rendered in spawned processes, so a
    script calling this needs the usual ``if __name__ == "__main__":`` guard.
    """
    if n_sequences < 1 or seconds <= 0 or fps <= 0 or scale <= 0:
        raise ValueError("n_sequences, seconds, fps and scale must be positive")
    root = Path(root)
    parameters = build_parameters(n_sequences, seconds, fps, scale, seed)
    if not force and is_complete(root, parameters):
        return root
    if root.exists() and not (
        root.is_dir() and ((root / MARKER).is_file() or not any(root.iterdir()))
    ):
        raise FileExistsError(f"{root} exists and is not a demo build; not replacing it")
    root.parent.mkdir(parents=True, exist_ok=True)
    _remove_stale(root)
    n_frames = int(round(seconds * fps))
    tmp = Path(tempfile.mkdtemp(prefix=f".{root.name}.building-", dir=root.parent))
    try:
        tmp.chmod(0o755)  # mkdtemp makes it private; the dataset is not

        jobs = [(i, n_frames, fps, scale, seed, tmp, n_sequences) for i in range(n_sequences)]
        for _ in _run(jobs, max(1, min(workers, n_sequences)), progress):
            pass
        atomic_write_text(tmp / MARKER, json.dumps(parameters, indent=2, sort_keys=True) + "\n")
        _replace_dir(tmp, root)
    finally:
        if tmp.exists():
            shutil.rmtree(tmp, ignore_errors=True)
    return root


def _run(jobs: list[tuple], workers: int, progress: bool):
    from tqdm import tqdm

    from hmpo.demo.stdio import import_pybullet_quietly

    import_pybullet_quietly()
    bar = tqdm(total=len(jobs), unit="seq", desc="demo dataset", disable=not progress)
    try:
        if workers == 1:
            for job in jobs:
                yield _job(job)
                bar.update()
            return
        # spawn: no pybullet client or thread state of the caller leaks into the workers.
        context = multiprocessing.get_context("spawn")
        with context.Pool(workers, initializer=import_pybullet_quietly) as pool:
            for result in pool.imap_unordered(_job, jobs):
                yield result
                bar.update()
    finally:
        bar.close()


def _remove_stale(root: Path, age_s: float = 3600.0) -> None:
    """Delete leftovers of killed builds beside ``root`` (a build takes minutes, not hours)."""
    for path in root.parent.glob(f".{root.name}.building-*"):
        try:
            if time.time() - path.stat().st_mtime > age_s:
                shutil.rmtree(path, ignore_errors=True)
        except OSError:
            pass


def _replace_dir(new: Path, root: Path) -> None:
    """Put the finished build ``new`` at ``root``, replacing an older build there."""
    if not root.exists():
        os.replace(new, root)
        return
    old = Path(tempfile.mkdtemp(prefix=f".{root.name}.old-", dir=root.parent))
    os.replace(root, old / "build")
    os.replace(new, root)
    shutil.rmtree(old, ignore_errors=True)


def dataset_bytes(root: Path) -> int:
    """Total size of the files under ``root``."""
    return sum(p.stat().st_size for p in Path(root).rglob("*") if p.is_file())


def main(argv: list[str] | None = None) -> int:
    """``hmpo demo-data``: build the embedded demo dataset."""
    parser = argparse.ArgumentParser(
        prog="hmpo demo-data",
        description="Build the embedded demo dataset (a Watch-n-Patch-layout dataset of a "
        "rendered person) unless it is already built with the same parameters.",
    )
    parser.add_argument("--root", type=Path, default=DEFAULT_ROOT)
    parser.add_argument("--sequences", type=int, default=10)
    parser.add_argument("--seconds", type=float, default=60.0)
    parser.add_argument("--fps", type=float, default=5.0)
    parser.add_argument(
        "--scale",
        type=float,
        default=0.25,
        help="image size relative to the Kinect v2 (1920x1080 colour)",
    )
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--workers", type=int, default=min(2, os.cpu_count() or 1))
    parser.add_argument("--force", action="store_true", help="rebuild even if already built")
    parser.add_argument("--quiet", action="store_true", help="no progress bar")
    args = parser.parse_args(argv)
    parameters = build_parameters(args.sequences, args.seconds, args.fps, args.scale, args.seed)
    if not args.force and is_complete(args.root, parameters):
        print(f"demo dataset: {args.root} is up to date")
        return 0
    start = time.perf_counter()
    try:
        build_demo_dataset(
            args.root,
            args.sequences,
            args.seconds,
            args.fps,
            args.scale,
            args.seed,
            args.workers,
            not args.quiet,
            args.force,
        )
    except (FileExistsError, ValueError) as e:
        print(f"hmpo demo-data: {e}", file=sys.stderr)
        return 1
    size = dataset_bytes(args.root) / 1e6
    n_frames = args.sequences * int(round(args.seconds * args.fps))
    print(
        f"demo dataset: {args.root}: {args.sequences} sequences, {n_frames} frames, "
        f"{size:.1f} MB in {time.perf_counter() - start:.1f} s"
    )
    return 0
