"""Benchmark: render every output from joint angles vs decode the same frame stored as files.

One core (the process is pinned to one CPU and OpenCV to one thread), the same frames and
configurations side by side: a synthetic 640x480 frame (textured colour, smooth depth) with
UTKinect intrinsics, the depth stream resampled to 640x480 with its own intrinsics and the
Kinect v1 depth-to-colour offset, and ``N_CONFIGS`` arm configurations whose gripper is in
view. Per configuration and repeat, back to back:

- ``render``: :meth:`RobotRenderer.render_frame` -- composited colour and depth, occlusion
  colour and depth, mask, link ids and the states of a 25-joint skeleton;
- ``decode``: the conventional storage of those outputs -- composited colour JPEG (q 90),
  16-bit depth PNG, occlusion colour PNG, 16-bit occlusion depth PNG, 8-bit mask PNG;
- ``tinyrenderer``: pybullet's TinyRenderer on the full meshes (one stream, robot alone).

``ratio_render_to_decode`` is render / decode; ``ratio_end_to_end`` adds the decode of the raw
frame (which on-demand rendering still needs) to the render. ``crop224_ms``: 224x224 windows
of both 640x480 streams around the gripper, each right after decoding its raw colour JPEG and
depth PNG, as the Dataset renders them; ``crop224_ms_mixed_workload``: the same crops in the
loop above, between full-frame renders, other levels of detail and TinyRenderer, whose
working sets evict the renderer's from the caches; ``crop224_from_1080p_ms``: a 448x448 window of a
1920x1080 Watch-n-Patch frame resampled to 224 plus the depth window of the same angle.

Times are per frame, median over repeats, mean over configurations; ``load_average`` is the
host's 1/5/15-minute load when the run starts and ends. ``python bench/bench_render.py``
prints the table.
"""

from __future__ import annotations

import os
import sys

if __name__ == "__main__":
    for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "NUMBA_NUM_THREADS"):
        os.environ.setdefault(_var, "1")
    sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

import contextlib  # noqa: E402
import time  # noqa: E402

import cv2  # noqa: E402
import numpy as np  # noqa: E402

from bench.run import load_average  # noqa: E402

N_CONFIGS = 16
REPEATS = 9


@contextlib.contextmanager
def _one_core():
    before = os.sched_getaffinity(0) if hasattr(os, "sched_getaffinity") else None
    threads = cv2.getNumThreads()
    cv2.setNumThreads(1)
    if before:
        os.sched_setaffinity(0, {max(before)})
    try:
        yield
    finally:
        cv2.setNumThreads(threads)
        if before:
            os.sched_setaffinity(0, before)


def _timed(fn, *args, **kwargs) -> float:
    start = time.perf_counter()
    fn(*args, **kwargs)
    return (time.perf_counter() - start) * 1e3


def _encode(out) -> list[bytes]:
    from hmpo.renderers import depth_to_u16

    def png(image) -> bytes:
        return cv2.imencode(".png", image)[1].tobytes()

    return [
        cv2.imencode(".jpg", out.colour[..., ::-1], [cv2.IMWRITE_JPEG_QUALITY, 90])[1].tobytes(),
        png(depth_to_u16(out.depth, 65.0)),
        png(np.ascontiguousarray(out.occlusion_colour[..., ::-1])),
        png(depth_to_u16(out.occlusion_depth, out.background_depth)),
        png((out.link_id + 1).astype(np.uint8)),
    ]


STORED = ("colour_jpeg", "depth_png16", "occlusion_colour_png", "occlusion_depth_png16", "mask_png")


def _decode_one(blob: bytes, k: int) -> None:
    flag = cv2.IMREAD_COLOR if k == 0 else cv2.IMREAD_UNCHANGED
    cv2.imdecode(np.frombuffer(blob, np.uint8), flag)


def _decode(blobs: list[bytes]) -> None:
    for k, blob in enumerate(blobs):
        _decode_one(blob, k)


_MEMORY_PROBE = """
import json, resource
def rss():
    with open('/proc/self/statm') as f:
        return int(f.read().split()[1]) * resource.getpagesize() / 2**20
start = rss()
import numpy as np
from hmpo.camera import UTKINECT_COLOUR, UTKINECT_DEPTH, KINECT_V1_DEPTH_TO_COLOUR
from hmpo import renderers
from hmpo.testing.images import synthetic_colour, synthetic_depth
imported = rss()
r = renderers.RobotRenderer().warmup()
built = rss()
cc, dc = UTKINECT_COLOUR, UTKINECT_DEPTH.scaled(2.0)
q = renderers.sample_arm_in_view(r.robot, cc, 1, seed=0)[0]
frame, scene = synthetic_colour(cc), synthetic_depth(dc)
for _ in range(20):
    r.render_frame(q, frame, scene, cc, dc, KINECT_V1_DEPTH_TO_COLOUR)
print(json.dumps({"import": imported - start, "build": built - imported,
                  "render": rss() - built, "nbytes": r.nbytes / 2**20}))
"""


def _memory() -> dict:
    """RSS growth of a fresh process: importing renderers (numba/LLVM, OpenCV), building one
    renderer (meshes, compiled kernels from the cache) and rendering 640x480 frames."""
    import json
    import subprocess

    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    env = dict(os.environ, PYTHONPATH=root + os.pathsep + os.environ.get("PYTHONPATH", ""))
    done = subprocess.run(
        [sys.executable, "-c", _MEMORY_PROBE], capture_output=True, text=True, env=env, check=True
    )
    m = json.loads(done.stdout.strip().splitlines()[-1])
    return {
        "rss_mb_import_renderers": m["import"],
        "rss_mb_build_renderer": m["build"],
        "rss_mb_render_640x480": m["render"],
        "renderer_nbytes_mb": m["nbytes"],
    }


def _crop_rois(robot, configs, colour, depth, offset, size, depth_size, out=None) -> list:
    """(colour Roi, depth Roi) per configuration, centred on the gripper in each stream."""
    from hmpo.renderers import Roi

    slot = robot.link_index("gripper_link")
    rois = []
    for q in configs:
        p = (np.linalg.inv(robot.camera_pose(q)[0]) @ robot.fk(q)[0, slot, :, 3])[:3]
        (u, v), _ = colour.project(p)
        (du, dv), _ = depth.project(p - offset)
        rois.append((Roi.centred(u, v, size, out), Roi.centred(du, dv, depth_size)))
    return rois


def _mask_stats(layer, ref) -> tuple[float, np.ndarray]:
    a, b = layer.mask, ref.mask
    both = a & b
    err = np.abs(layer.depth[both].astype(np.float64) - ref.depth[both])
    return float((a & b).sum() / max((a | b).sum(), 1)), err


def _profile(renderer, q, frame, scene, cc, dc, offset, skeleton) -> dict:
    """Where one render_frame's time goes (best of 5 per stage)."""
    from hmpo.renderers import composite, joint_occlusion

    rasterizer = renderer._ensure()
    best: dict[str, float] = {}

    def stage(name, fn, *args):
        t0 = time.perf_counter()
        value = fn(*args)
        best[name] = min(best.get(name, np.inf), (time.perf_counter() - t0) * 1e3)
        return value

    translate = np.eye(4)
    translate[:3, 3] = -offset
    for _ in range(5):
        transforms = stage("fk_and_transforms", renderer.part_transforms, q)
        colour = stage("draw_colour_stream", rasterizer.draw, transforms, cc)
        depth = stage("draw_depth_stream", rasterizer.draw, translate @ transforms, dc, True)
        stage("composite", composite, frame, scene, colour, depth, offset)
        stage("joint_occlusion", joint_occlusion, colour, skeleton)
    return {f"profile_{k}_ms": v for k, v in best.items()}


def run(n_configs: int = N_CONFIGS, repeats: int = REPEATS) -> dict:
    from hmpo.camera import (
        KINECT_V1_DEPTH_TO_COLOUR,
        KINECT_V2_DEPTH_TO_COLOUR,
        UTKINECT_COLOUR,
        UTKINECT_DEPTH,
        WATCHNPATCH_COLOUR,
        WATCHNPATCH_DEPTH,
    )
    from hmpo.renderers import RobotRenderer, TinyRendererReference, sample_arm_in_view
    from hmpo.renderers.robot_adapter import default_robot
    from hmpo.testing.images import synthetic_colour, synthetic_depth

    load_start = load_average()
    cc, dc = UTKINECT_COLOUR, UTKINECT_DEPTH.scaled(2.0)
    offset = np.asarray(KINECT_V1_DEPTH_TO_COLOUR)
    robot = default_robot()
    frame, scene = synthetic_colour(cc), synthetic_depth(dc)
    configs = sample_arm_in_view(robot, cc, n_configs, seed=0)
    rng = np.random.default_rng(0)
    skeleton = np.column_stack(
        [rng.uniform(-0.6, 0.6, 25), rng.uniform(-0.5, 0.5, 25), rng.uniform(1.5, 3.5, 25)]
    )
    figures: dict = {}

    t0 = time.perf_counter()
    renderer = RobotRenderer().warmup()
    figures["renderer_build_s"] = time.perf_counter() - t0
    renderers = {
        "low": RobotRenderer(detail="low").warmup(),
        "full": RobotRenderer(detail="full").warmup(),
    }
    reference = TinyRendererReference()
    reference.render_layer(configs[0], cc)

    outputs = [
        renderer.render_frame(q, frame, scene, cc, dc, offset, skeleton=skeleton) for q in configs
    ]
    blobs = [_encode(out) for out in outputs]
    # Crops around the gripper: 224x224 of both 640x480 streams, and a 448x448 window of a
    # 1920x1080 frame resampled to 224 (Watch-n-Patch) with the depth window of equal angle.
    rois = _crop_rois(robot, configs, cc, dc, offset, 224, 224)
    wc, wd, w_offset = WATCHNPATCH_COLOUR, WATCHNPATCH_DEPTH, np.asarray(KINECT_V2_DEPTH_TO_COLOUR)
    w_configs = sample_arm_in_view(robot, wc, n_configs, seed=1)
    w_frame, w_scene = synthetic_colour(wc), synthetic_depth(wd)
    w_size = int(round(448 * wd.fx / wc.fx))
    w_rois = _crop_rois(robot, w_configs, wc, wd, w_offset, 448, w_size, out=224)

    scene_args = (frame, scene, cc, dc, offset)
    kinds = ("render", "decode", "crop", "crop_mixed", "crop1080", "low", "full", "tiny", *STORED)
    times = {k: np.zeros((repeats, n_configs)) for k in kinds}
    with _one_core():
        for r in range(repeats):
            for i, q in enumerate(configs):
                args = (q, *scene_args)
                times["render"][r, i] = _timed(renderer.render_frame, *args, skeleton=skeleton)
                times["decode"][r, i] = _timed(_decode, blobs[i])
                for k, name in enumerate(STORED):
                    times[name][r, i] = _timed(_decode_one, blobs[i][k], k)
                times["crop_mixed"][r, i] = _timed(
                    renderer.render_frame,
                    *args,
                    skeleton=skeleton,
                    colour_roi=rois[i][0],
                    depth_roi=rois[i][1],
                )
                times["crop1080"][r, i] = _timed(
                    renderer.render_frame,
                    w_configs[i],
                    w_frame,
                    w_scene,
                    wc,
                    wd,
                    w_offset,
                    skeleton=skeleton,
                    colour_roi=w_rois[i][0],
                    depth_roi=w_rois[i][1],
                )
                for name, other in renderers.items():
                    times[name][r, i] = _timed(other.render_frame, *args, skeleton=skeleton)
                if r < 2:
                    times["tiny"][r, i] = _timed(reference.render_layer, q, cc)
        # The Dataset's own sequence: decode the frame's raw colour JPEG and depth PNG, then
        # render the crop (no full-frame renders or other renderers in between).
        for r in range(repeats):
            for i, q in enumerate(configs):
                _decode_one(blobs[i][0], 0)
                _decode_one(blobs[i][1], 1)
                times["crop"][r, i] = _timed(
                    renderer.render_frame,
                    q,
                    *scene_args,
                    skeleton=skeleton,
                    colour_roi=rois[i][0],
                    depth_roi=rois[i][1],
                )
        profile_q = configs[int(np.argmax([o.mask.sum() for o in outputs]))]
        figures.update(_profile(renderer, profile_q, frame, scene, cc, dc, offset, skeleton))
    per_config = {k: np.median(v if k != "tiny" else v[:2], axis=0) for k, v in times.items()}
    render, decode = per_config["render"].mean(), per_config["decode"].mean()
    figures.update(
        {
            "render_ms_640x480": render,
            "decode_ms_640x480": decode,
            "ratio_render_to_decode": render / decode,
            "ratio_render_to_decode_worst_config": float(
                np.max(per_config["render"] / per_config["decode"])
            ),
            "render_ms_640x480_max_config": float(per_config["render"].max()),
            "crop224_ms": per_config["crop"].mean(),
            "crop224_ms_max_config": float(per_config["crop"].max()),
            "crop224_ms_mixed_workload": per_config["crop_mixed"].mean(),
            "crop224_from_1080p_ms": per_config["crop1080"].mean(),
            "render_ms_640x480_detail_low": per_config["low"].mean(),
            "render_ms_640x480_detail_full": per_config["full"].mean(),
            "tinyrenderer_ms_640x480": per_config["tiny"].mean(),
            "robot_pixels_mean": float(np.mean([o.mask.sum() for o in outputs])),
            "stored_kb_per_frame": float(np.mean([sum(map(len, b)) for b in blobs]) / 1024),
        }
    )
    figures.update({f"decode_ms_{name}": per_config[name].mean() for name in STORED})
    # On demand still decodes the raw frame (colour JPEG + depth PNG, the same cost as the
    # composited ones): end to end, that plus the render against decoding all five files.
    raw = per_config["colour_jpeg"] + per_config["depth_png16"]
    figures["ratio_end_to_end"] = float((raw + per_config["render"]).mean() / decode)
    # Accuracy of each level of detail against TinyRenderer on the full meshes.
    for name, other in (("fine", renderer), *renderers.items()):
        ious, errs = [], []
        for q in configs:
            iou, err = _mask_stats(other.render_layer(q, cc), reference.render_layer(q, cc))
            ious.append(iou)
            errs.append(err)
        err = np.concatenate(errs) * 1e3
        figures[f"iou_{name}_vs_tinyrenderer_min"] = float(np.min(ious))
        figures[f"iou_{name}_vs_tinyrenderer_mean"] = float(np.mean(ious))
        figures[f"depth_err_{name}_median_mm"] = float(np.median(err))
        figures[f"depth_err_{name}_p95_mm"] = float(np.percentile(err, 95))
    figures["mesh_triangles_fine"] = renderer.mesh.n_faces
    figures["mesh_triangles_low"] = renderers["low"].mesh.n_faces
    figures["mesh_triangles_full"] = renderers["full"].mesh.n_faces
    reference.close()
    figures.update(_memory())
    figures["load_average"] = {"start": load_start, "end": load_average()}
    return figures


def main() -> int:
    from bench.run import print_figures

    print_figures("render", run())
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
