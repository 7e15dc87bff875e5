"""OcclusionDataset on a small demo dataset augmented by the real pipeline.

The product is built once per module: the demo builder (3 sequences x 4 s at 5 fps, 480x270
colour, 128x106 depth) and ``run_job`` (index, robot, occlusion, folds). Expected values
are read back from the manifest table and the raw reader, not from the Dataset's own index.
"""

import json
import pickle
import subprocess
import sys

import cv2
import numpy as np
import pyarrow as pa
import pytest
import torch
from torch.utils.data import DataLoader, DistributedSampler, Subset

from hmpo.demo.build import build_demo_dataset
from hmpo.labels import OCCLUDED, OUTSIDE, future_frames
from hmpo.loaders import get_reader
from hmpo.loaders.dataset import BACKGROUND_DEPTH, CHANNELS, IGNORE_INDEX, OcclusionDataset
from hmpo.loaders.dataset_prerender import prerender
from hmpo.manifests import load_info, read_manifest, write_info, write_manifest
from hmpo.manifests.layout import manifest_path
from hmpo.manifests.schema import FUTURE_OFFSETS_S
from hmpo.pipeline.runner import run_job
from hmpo.pipeline.spec import JobSpec
from hmpo.renderers import Roi

FPS = 5.0
S = 224


@pytest.fixture(scope="module")
def product(tmp_path_factory):
    base = tmp_path_factory.mktemp("dataset")
    root = build_demo_dataset(
        base / "demo", n_sequences=3, seconds=4.0, fps=FPS, scale=0.25, workers=1, progress=False
    )
    out = base / "manifests"
    job = run_job(JobSpec("demo", str(root), str(out)), executor="serial")
    assert job.ok
    return root, out


@pytest.fixture(scope="module")
def table(product):
    return read_manifest(product[1])


@pytest.fixture(scope="module")
def ds(product):
    return OcclusionDataset(product[1], split="all")


def _rows(table, **where):
    mask = np.ones(table.num_rows, dtype=bool)
    for column, value in where.items():
        mask &= np.asarray(table.column(column).to_pylist()) == value
    return np.flatnonzero(mask)


def _skeleton(table, row):
    return np.asarray(table.column("skeleton")[int(row)].as_py(), dtype=np.float32)


def _occluded_rows(table):
    states = np.asarray(table.column("joint_state").to_pylist())
    aug = np.asarray(table.column("augmented").to_pylist())
    return np.flatnonzero(aug & (states == OCCLUDED).any(axis=1))


def _same(a: dict, b: dict) -> None:
    assert a.keys() == b.keys()
    for key in a:
        assert torch.equal(a[key], b[key]), key


# --------------------------------------------------------------------------------- contract
def test_sample_contract(ds, table):
    h, j, k = 4, ds.n_joints, len(FUTURE_OFFSETS_S)
    sample = ds[int(_occluded_rows(table)[0])]
    shapes = {
        "colour": ((h, 3, S, S), torch.float32),
        "depth": ((h, 1, S, S), torch.float32),
        "occlusion_colour": ((h, 3, S, S), torch.float32),
        "occlusion_depth": ((h, 1, S, S), torch.float32),
        "skeleton": ((h, j, 3), torch.float32),
        "skeleton_visible": ((h, j), torch.bool),
        "history_pad": ((h,), torch.bool),
        "crop_window": ((h, 3), torch.float32),
        "future_joints": ((k, j, 3), torch.float32),
        "future_joints_valid": ((k, j), torch.bool),
        "future_pad": ((k,), torch.bool),
        "action": ((), torch.int64),
        "action_original": ((), torch.int64),
        "confidence": ((), torch.float32),
        "visibility": ((k, j), torch.float32),
        "augmented": ((), torch.bool),
        "index": ((), torch.int64),
    }
    assert set(sample) == set(shapes)
    for key, (shape, dtype) in shapes.items():
        assert tuple(sample[key].shape) == shape and sample[key].dtype == dtype, key
    for key in ("colour", "occlusion_colour"):
        assert 0.0 <= sample[key].min() and sample[key].max() == 1.0
    assert sample["occlusion_depth"].max() == BACKGROUND_DEPTH
    # The crop window is the colour crop's centre ray and side in normalised camera units.
    roi, cam = ds.crop_for(int(sample["index"])).colour, ds.colour_camera
    assert (sample["crop_window"] == sample["crop_window"][-1]).all()  # one window per sample
    x, y, side = sample["crop_window"][-1].tolist()
    assert x * cam.fx + cam.cx == pytest.approx(roi.x0 + roi.width / 2, abs=1e-3)
    assert y * cam.fy + cam.cy == pytest.approx(roi.y0 + roi.height / 2, abs=1e-3)
    assert side * cam.fx == pytest.approx(roi.width, abs=1e-3)
    assert sample["occlusion_colour"].min() < 1.0  # the robot is in this one
    assert set(sample["visibility"].unique().tolist()) <= {-1.0, 0.0, 1.0}
    assert ds.classes == sorted(ds.classes) and "occluded" in ds.classes
    assert ds.classes[ds.occluded_index] == "occluded" and ds.ignore_index == IGNORE_INDEX
    assert ds.channels == CHANNELS and ds.fps == FPS and ds.joint_set.n_joints == j
    assert np.allclose(ds.delta_timestamps, [-0.6, -0.4, -0.2, 0.0])


def test_labels_and_scalars_follow_the_manifest(ds, table):
    labels = table.column("label").to_pylist()
    originals = table.column("label_original").to_pylist()
    conf = table.column("confidence").to_numpy()
    vis = np.asarray(table.column("future_visibility").to_pylist(), dtype=np.float32)
    skeleton_only = OcclusionDataset(ds.manifest_dir, split="all", channels=("skeleton",))
    for i in range(len(skeleton_only)):
        s = skeleton_only[i]
        row = int(s["index"])
        assert ds.classes[int(s["action"])] == labels[row]
        assert ds.classes[int(s["action_original"])] == originals[row]
        assert float(s["confidence"]) == conf[row]
        assert np.array_equal(s["visibility"].numpy(), vis[row])
        assert bool(s["augmented"]) == table.column("augmented")[row].as_py()


def test_splits_partition_rows_by_fold(product, table):
    folds = table.column("fold").to_numpy()
    fold = int(folds[0])
    train = OcclusionDataset(product[1], split="train", fold=fold, channels=("skeleton",))
    val = OcclusionDataset(product[1], split="val", fold=fold, channels=("skeleton",))
    assert set(train.rows) | set(val.rows) == set(range(table.num_rows))
    assert not set(train.rows) & set(val.rows)
    assert np.all(folds[val.rows] == fold) and np.all(folds[train.rows] != fold)
    aug = table.column("augmented").to_numpy(zero_copy_only=False)
    assert aug[val.rows].any() and (~aug[val.rows]).any()  # both versions are samples
    only = OcclusionDataset(product[1], split="all", channels=("skeleton",), augmented=False)
    assert not aug[only.rows].any() and len(only) == table.num_rows // 2
    with pytest.raises(ValueError):
        OcclusionDataset(product[1], split="test")


def test_channel_subset(product):
    ds = OcclusionDataset(product[1], split="val", channels=("occlusion_depth", "skeleton"))
    sample = ds[1]
    assert "occlusion_depth" in sample and "skeleton" in sample
    assert not {"colour", "depth", "occlusion_colour"} & set(sample)
    with pytest.raises(ValueError):
        OcclusionDataset(product[1], channels=("rgb",))


# ---------------------------------------------------------------------------------- images
def test_original_rows_are_the_raw_crop(ds, product, table):
    reader = get_reader("demo", product[0])
    for row in _rows(table, augmented=False, frame_index=5)[:2]:
        s = ds[int(row)]
        crops = ds.crop_for(int(row))
        colour = reader.load_colour(table.column("colour_path")[int(row)].as_py())
        depth = reader.load_depth(table.column("depth_path")[int(row)].as_py())
        got = np.round(s["colour"][-1].permute(1, 2, 0).numpy() * 255).astype(np.uint8)
        assert np.array_equal(got, crops.colour.crop(colour))
        expected_depth = crops.depth.crop(depth, nearest=True)
        # A depth window smaller than S is cut at its own size, then upsampled.
        expected_depth = cv2.resize(expected_depth, (S, S), interpolation=cv2.INTER_NEAREST_EXACT)
        assert np.array_equal(s["depth"][-1, 0].numpy(), expected_depth)
        assert torch.all(s["occlusion_colour"] == 1.0)
        assert torch.all(s["occlusion_depth"] == BACKGROUND_DEPTH)


def test_crop_contains_the_person_in_view(ds, table):
    rows = np.arange(0, table.num_rows, 7)
    for row in rows:
        crops = ds.crop_for(int(row))
        camera = crops.colour.camera(ds.colour_camera)
        joints = _skeleton(table, row)
        # Every joint the full image shows (close up, the legs leave it) is in the crop.
        in_image = ds.colour_camera.contains(ds.colour_camera.project(joints)[0])
        assert in_image.sum() >= 12, row
        pixels, _ = camera.project(joints[in_image])
        assert camera.contains(pixels).all(), row
        # ... and the person fills a good part of it, not a corner.
        extent = np.ptp(pixels, axis=0).max()
        assert extent > 0.4 * S


def test_visible_crops_box_only_the_joints_in_view(product, table):
    visible = OcclusionDataset(product[1], split="all", crop_joints="visible")
    recorded = OcclusionDataset(product[1], split="all")
    states = np.asarray(table.column("joint_state").to_pylist())
    moved = 0
    for row in _occluded_rows(table):
        hidden = states[row] == OCCLUDED
        camera = recorded.colour_camera
        pixels, z = camera.project(_skeleton(table, row).astype(np.float64))
        seen = camera.contains(pixels) & (z > 0) & ~hidden
        if not seen.any():
            continue
        u, v, side, depth = visible.boxes_augmented[visible.index.row_frame[row]]
        # The box of the joints in view alone (margin 0.15 a side, at least 0.25 of the height).
        lo, hi = pixels[seen].min(axis=0), pixels[seen].max(axis=0)
        assert np.allclose([u, v], (lo + hi) / 2), row
        assert np.isclose(side, max((hi - lo).max() * 1.3, 0.25 * camera.height)), row
        assert np.isclose(depth, np.median(z[seen])), row
        moved += not np.allclose([u, v], recorded.boxes[visible.index.row_frame[row]][:2])
    assert moved > 0
    # Original rows keep the recorded skeleton's crop.
    for row in _rows(table, augmented=False)[:20]:
        assert visible.crop_for(int(row)) == recorded.crop_for(int(row))
    with pytest.raises(ValueError, match="crop_joints"):
        OcclusionDataset(product[1], split="all", crop_joints="amodal")


def test_depth_crop_covers_the_same_region(ds, product, table):
    # Original rows: the depth at each projected joint is the person's surface, near the joint.
    errors = []
    for row in _rows(table, augmented=False)[::5]:
        s = ds[int(row)]
        crops = ds.crop_for(int(row))
        roi = crops.depth
        camera = Roi(roi.x0, roi.y0, roi.width, roi.height, S, S).camera(ds.depth_camera)
        joints = _skeleton(table, row) - ds.depth_to_colour
        pixels, z = camera.project(joints)
        u = np.clip(np.round(pixels[:, 0]).astype(int), 0, S - 1)
        v = np.clip(np.round(pixels[:, 1]).astype(int), 0, S - 1)
        errors.append(np.median(np.abs(s["depth"][-1, 0].numpy()[v, u] - z)))
    assert np.median(errors) < 0.2


def test_robot_drawn_over_occluded_joints(ds, table):
    states = np.asarray(table.column("joint_state").to_pylist())
    checked = 0
    for row in _occluded_rows(table)[:6]:
        s = ds[int(row)]
        crops = ds.crop_for(int(row))
        camera = crops.colour.camera(ds.colour_camera)
        pixels, _ = camera.project(_skeleton(table, row))
        # The pipeline's test: robot within 2 px of the joint at full resolution.
        r = int(np.ceil(2 * S / crops.colour.width)) + 1
        robot = (s["occlusion_colour"][-1] < 1.0).any(dim=0).numpy()
        for j in np.flatnonzero(states[row] == OCCLUDED):
            u, v = np.round(pixels[j]).astype(int)
            window = robot[max(v - r, 0) : v + r + 1, max(u - r, 0) : u + r + 1]
            assert window.any(), (row, j)
            checked += 1
        occluded_depth = s["occlusion_depth"][-1, 0]
        assert (occluded_depth < BACKGROUND_DEPTH).any()
    assert checked > 0


def test_skeleton_zeroes_occluded_joints(ds, table):
    states = np.asarray(table.column("joint_state").to_pylist())
    for row in _occluded_rows(table)[:4]:
        s = ds[int(row)]
        occluded = states[row] == OCCLUDED
        skeleton = s["skeleton"][-1].numpy()
        assert np.all(skeleton[occluded] == 0.0)
        assert np.array_equal(skeleton[~occluded], _skeleton(table, row)[~occluded])
        assert np.array_equal(s["skeleton_visible"][-1].numpy(), ~occluded)
        original = ds[int(row) - 1]  # the same frame without the robot
        assert not original["augmented"] and original["skeleton_visible"][-1].all()


# ---------------------------------------------------------------------------- time windows
def test_history_window_and_padding(ds, table):
    sequence = table.column("sequence")[0].as_py()
    skeleton_only = OcclusionDataset(ds.manifest_dir, split="all", channels=("skeleton",))
    for frame, pad in [(0, [1, 1, 1, 0]), (1, [1, 1, 0, 0]), (3, [0, 0, 0, 0]), (10, [0] * 4)]:
        for augmented in (False, True):
            [row] = _rows(table, sequence=sequence, frame_index=frame, augmented=augmented)
            s = skeleton_only[int(row)]
            assert s["history_pad"].tolist() == [bool(p) for p in pad]
            for slot, f in enumerate(max(frame + d, 0) for d in (-3, -2, -1, 0)):
                [src] = _rows(table, sequence=sequence, frame_index=f, augmented=augmented)
                expected = _skeleton(table, src)
                hidden = np.asarray(table.column("joint_state")[int(src)].as_py()) == OCCLUDED
                expected[hidden] = 0.0
                assert np.array_equal(s["skeleton"][slot].numpy(), expected)


def test_future_targets_and_end_padding(ds, table):
    # The frame nearest t + h (within half a period) as the pipeline chose it for the
    # manifest's future_visibility; at 5 fps, 0.5 s steps fall between frames.
    sequence = table.column("sequence")[0].as_py()
    originals = _rows(table, sequence=sequence, augmented=False)
    n = len(originals)
    t = table.column("timestamp").to_numpy()[originals]
    nearest = future_frames(t, FUTURE_OFFSETS_S, 0.5 / FPS)
    skeleton_only = OcclusionDataset(ds.manifest_dir, split="all", channels=("skeleton",))
    for frame in (0, 7, n - 4, n - 1):
        [row] = _rows(table, sequence=sequence, frame_index=frame, augmented=True)
        s = skeleton_only[int(row)]
        for k, h in enumerate(FUTURE_OFFSETS_S):
            target = int(nearest[frame, k])
            if t[frame] + h <= t[-1] + 0.5 / FPS:
                assert abs(t[target] - t[frame] - h) <= 0.5 / FPS + 1e-9
                assert not s["future_pad"][k]
                src = originals[target]
                assert np.array_equal(s["future_joints"][k].numpy(), _skeleton(table, src))
                assert s["future_joints_valid"][k].all()
            else:
                assert target == -1
                assert s["future_pad"][k] and not s["future_joints_valid"][k].any()
                assert torch.all(s["future_joints"][k] == 0) and torch.all(s["visibility"][k] == -1)
    assert s["future_pad"].all()  # the last frame has no future at all


def test_horizons_not_in_the_manifest(ds, table):
    short = OcclusionDataset(
        ds.manifest_dir, split="all", channels=("skeleton",), horizons=(0.2, 1.0)
    )
    full = OcclusionDataset(ds.manifest_dir, split="all", channels=("skeleton",))
    for row in _occluded_rows(table)[:5]:
        a, b = short[int(row)], full[int(row)]
        # 1.0 s is stored; the derived rule must agree with the manifest's column there.
        assert torch.equal(a["visibility"][1], b["visibility"][1])
        assert torch.equal(a["future_joints"][1], b["future_joints"][1])


# --------------------------------------------------------------------- workers, samplers
def test_dataloader_workers_match_single_process(ds, table):
    picks = [int(r) for r in _occluded_rows(table)[:4]] + [0, 1, 38, 39]
    subset = Subset(ds, picks)
    batches0 = list(DataLoader(subset, batch_size=4, num_workers=0))
    batches2 = list(DataLoader(subset, batch_size=4, num_workers=2))
    assert len(batches0) == len(batches2) == 2
    for a, b in zip(batches0, batches2, strict=True):
        _same(a, b)
    assert batches0[0]["index"].tolist() == picks[:4]


def test_spawned_worker_rebuilds_from_the_pickle(ds, table):
    picks = [int(_occluded_rows(table)[0]), 0]
    subset = Subset(ds, picks)
    loader = DataLoader(subset, batch_size=2, num_workers=1, multiprocessing_context="spawn")
    _same(next(iter(loader)), next(iter(DataLoader(subset, batch_size=2))))


def test_subset_and_distributed_sampler(product):
    ds = OcclusionDataset(product[1], split="train", channels=("skeleton",))
    _same(Subset(ds, [5, 2])[0], ds[5])
    shards = []
    for rank in range(2):
        sampler = DistributedSampler(ds, num_replicas=2, rank=rank, shuffle=True, seed=3)
        sampler.set_epoch(1)
        loader = DataLoader(ds, batch_size=8, sampler=sampler)
        shards.append(torch.cat([b["index"] for b in loader]).tolist())
    assert len(shards[0]) == len(shards[1]) == (len(ds) + 1) // 2
    assert set(shards[0]) | set(shards[1]) == set(ds.rows.tolist())
    if len(ds) % 2 == 0:
        assert not set(shards[0]) & set(shards[1])


def test_epochs_and_seeds(product, table):
    row = int(_occluded_rows(table)[0])
    plain = OcclusionDataset(product[1], split="all", channels=("colour",))
    first = plain[row]
    plain.set_epoch(5)
    _same(plain[row], first)  # without jitter the epoch changes nothing

    jitter = OcclusionDataset(product[1], split="all", channels=("colour",), crop_jitter=0.1)
    jitter.set_epoch(1)
    a = jitter[row]
    crop_a = jitter.crop_for(row)
    again = OcclusionDataset(product[1], split="all", channels=("colour",), crop_jitter=0.1)
    again.set_epoch(1)
    _same(again[row], a)  # same seed and epoch: same tensors
    again.set_epoch(2)
    assert again.crop_for(row) != crop_a
    other = OcclusionDataset(product[1], split="all", channels=("colour",), crop_jitter=0.1, seed=1)
    other.set_epoch(1)
    assert other.crop_for(row) != crop_a


def test_pickles_small_without_process_state(ds):
    ds[1]  # builds the reader and renderer in this process
    data = pickle.dumps(ds)
    assert len(data) < 1_000_000
    clone = pickle.loads(data)
    assert clone._state is None
    _same(clone[1], ds[1])


def test_import_loaders_stays_light():
    code = (
        "import sys, hmpo.loaders; assert 'torch' not in sys.modules; hmpo.loaders.OcclusionDataset"
    )
    subprocess.run([sys.executable, "-c", code], check=True)


# ------------------------------------------------------------------- prerendered baseline
def test_prerendered_files_give_the_same_samples(product, tmp_path):
    on_demand = OcclusionDataset(product[1], split="val")
    picks = list(range(0, len(on_demand), 3))
    prerender(on_demand, tmp_path / "pre", indices=picks)
    files = OcclusionDataset(product[1], split="val", prerendered_dir=tmp_path / "pre")
    for i in picks:
        a, b = on_demand[i], files[i]
        for key in a:
            if "depth" in key:  # 16-bit millimetres
                assert torch.allclose(a[key], b[key], atol=5.1e-4), key
            else:
                assert torch.equal(a[key], b[key]), key
    with pytest.raises(KeyError, match="not prerendered"):
        files[1]
    with pytest.raises(ValueError, match="other parameters"):
        OcclusionDataset(product[1], split="val", crop=112, prerendered_dir=tmp_path / "pre")
    with pytest.raises(ValueError, match="jitter"):
        OcclusionDataset(product[1], split="val", crop_jitter=0.1, prerendered_dir=tmp_path / "pre")


# ---------------------------------------------------------------------- edge cases, roots
def test_data_root_resolution(product, tmp_path):
    root, out = product
    explicit = OcclusionDataset(out, split="val", data_root=root)
    assert explicit.data_root == root.resolve()
    copy = tmp_path / "copy"
    copy.mkdir()
    for name in ("info.json",):
        (copy / name).write_bytes((out / name).read_bytes())
    for stage in ("index", "robot", "occlusion", "folds"):
        (copy / stage).symlink_to(out / stage)
    # info.json records the root absolute: a copy elsewhere (no report.json) still finds it.
    assert OcclusionDataset(copy, split="val").data_root == root.resolve()
    info = json.loads((copy / "info.json").read_text())
    del info["root"], info["info_version"]  # a product of an older hmpo
    write_info(copy, info)
    with pytest.raises(ValueError, match="data_root"):
        OcclusionDataset(copy, split="val")  # no report.json: nothing says where frames are
    OcclusionDataset(copy, split="val", channels=("skeleton",))  # no images, no root needed


def test_missing_skeleton_falls_back_to_the_last_crop(product, tmp_path):
    root, out = product
    info = load_info(out)
    sequence = info["sequences"][0]["name"]
    table = read_manifest(out, sequences=[sequence])
    # Frames 5 and 6 lost entirely (3 + 0.5 s falls between them), joint 3 missing in frame 8.
    lost = (5, 6)
    skeleton = np.asarray(table.column("skeleton").to_pylist(), dtype=np.float32)
    states = np.asarray(table.column("joint_state").to_pylist(), dtype=np.int8)
    frames = table.column("frame_index").to_numpy()
    skeleton[np.isin(frames, lost)] = np.nan
    states[np.isin(frames, lost)] = OUTSIDE
    skeleton[frames == 8, 3] = np.nan
    states[frames == 8, 3] = OUTSIDE
    j = skeleton.shape[1]
    columns = {
        "skeleton": pa.array(skeleton.tolist(), type=table.schema.field("skeleton").type),
        "joint_state": pa.array(states.tolist(), type=table.schema.field("joint_state").type),
    }
    for name, column in columns.items():
        i = table.schema.get_field_index(name)
        table = table.set_column(i, table.schema.field(i), column)
    derived = tmp_path / "derived"
    path = manifest_path(derived, "folds", sequence)
    path.parent.mkdir(parents=True)
    sha, _ = write_manifest(table, path, "folds", j)
    info = json.loads(json.dumps(info))
    entry = info["sequences"][0]
    entry["files"] = {"folds": {"path": f"folds/{path.name}", "sha256": sha}}
    info["sequences"] = [entry]
    write_info(derived, info)

    ds = OcclusionDataset(derived, split="all", data_root=root)
    augmented = table.column("augmented").to_numpy(zero_copy_only=False)
    [row] = np.flatnonzero((frames == 6) & augmented)
    [previous] = np.flatnonzero((frames == 4) & augmented)
    assert ds.crop_for(int(row)) == ds.crop_for(int(previous))
    s = ds[int(row)]
    assert not s["skeleton_visible"][-1].any() and torch.all(s["skeleton"][-1] == 0)
    assert torch.isfinite(s["colour"]).all()
    [before] = np.flatnonzero((frames == 3) & ~augmented)
    t = ds[int(before)]  # frame 3: +0.5 s is frame 5 or 6 (lost), +1.0 s frame 8
    assert not t["future_joints_valid"][0].any() and torch.all(t["future_joints"][0] == 0)
    assert not t["future_joints_valid"][1, 3] and t["future_joints_valid"][1].sum() == j - 1
