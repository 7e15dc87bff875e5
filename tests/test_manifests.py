"""Manifest schema, validation on write and read, info.json, and readability by other tools."""

import hashlib
import json
import re

import duckdb
import numpy as np
import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq
import pytest

from hmpo.action_kinds import ActionKinds
from hmpo.atomic import atomic_write_bytes, remove_stale_temporaries
from hmpo.loaders import get_reader
from hmpo.manifests import (
    INFO_FILE,
    SCHEMA_VERSION,
    ManifestError,
    ManifestInfo,
    column_types,
    load_info,
    read_manifest,
    read_manifest_file,
    stage_schema,
    table_bytes,
    validate_table,
    write_manifest,
)
from hmpo.manifests.info import write_info
from hmpo.manifests.layout import sequence_name, unit_name
from hmpo.manifests.schema import META_VERSION
from hmpo.occlusion_params import OcclusionParams
from hmpo.pipeline.runner import run_job
from hmpo.pipeline.spec import JobSpec
from hmpo.renderers.occlusion_probe import OcclusionProbe
from hmpo.renderers.skeleton_occlusion import joint_occlusion
from hmpo.robot import load_fetch
from hmpo.testing.walking import build_dataset


@pytest.fixture(scope="module")
def product(tmp_path_factory):
    root = tmp_path_factory.mktemp("raw")
    build_dataset(root, n_sequences=2, n_frames=10, seed=5)
    out = tmp_path_factory.mktemp("manifests")
    job = run_job(JobSpec("watchnpatch", str(root), str(out)), executor="serial")
    assert job.ok
    return out


def _first_file(out, stage="folds"):
    return sorted((out / stage).glob("*.parquet"))[0]


def _with_version(table: pa.Table, version: bytes) -> pa.Table:
    meta = dict(table.schema.metadata)
    meta[META_VERSION] = version
    return table.replace_schema_metadata(meta)


def test_final_columns_and_types(product):
    table = read_manifest(product)
    assert table.schema.equals(stage_schema("folds", 25), check_metadata=False)
    f32, i8 = pa.float32(), pa.int8()
    assert table.schema.field("skeleton").type.equals(pa.list_(pa.list_(f32, 3), 25))
    assert table.schema.field("robot_q").type.equals(pa.list_(f32, 10))
    assert table.schema.field("future_visibility").type.equals(pa.list_(pa.list_(i8, 25), 6))
    info = load_info(product)
    assert info["columns"] == column_types("folds", 25)
    assert info["schema_version"] == SCHEMA_VERSION
    for key in ("dataset", "fps", "joint_set", "robot", "camera", "stages", "counts", "folds"):
        assert key in info
    assert info["robot"]["description_hash"] and len(info["robot"]["joint_names"]) == 10
    assert set(info["stages"]) == {"index", "robot", "occlusion", "folds"}


def test_no_images_are_stored(product):
    for path in product.rglob("*"):
        assert path.suffix in ("", ".parquet", ".json"), path
    table = read_manifest(product)
    assert not any(pa.types.is_binary(f.type) for f in table.schema)


def test_newer_or_unknown_schema_versions_are_refused(product, tmp_path):
    table = pq.read_table(_first_file(product))
    for version, message in ((b"99", "newer than this hmpo reads"), (b"0", "unknown schema"),
                             (b"x", "unreadable schema version")):  # fmt: skip
        path = tmp_path / "bad.parquet"
        pq.write_table(_with_version(table, version), path)
        with pytest.raises(ManifestError, match=message) as error:
            read_manifest_file(path)
        assert str(path) in str(error.value)
    pq.write_table(table.replace_schema_metadata({}), tmp_path / "plain.parquet")
    with pytest.raises(ManifestError, match="not an hmpo manifest"):
        read_manifest_file(tmp_path / "plain.parquet")
    (tmp_path / "junk.parquet").write_bytes(b"not parquet")
    with pytest.raises(ManifestError, match="not a readable Parquet file"):
        read_manifest_file(tmp_path / "junk.parquet")


def test_info_versions_are_checked(product, tmp_path):
    info = load_info(product)
    write_info(tmp_path, info)
    assert load_info(tmp_path) == info
    (tmp_path / "info.json").write_text(json.dumps({**info, "schema_version": SCHEMA_VERSION + 1}))
    with pytest.raises(ManifestError, match="newer"):
        load_info(tmp_path)
    with pytest.raises(ManifestError, match="no info.json"):
        load_info(tmp_path / "nowhere")


def test_validation_on_write_rejects_bad_tables(product, tmp_path):
    table = pq.read_table(_first_file(product))
    target = tmp_path / "x.parquet"
    with pytest.raises(ManifestError, match="expected 'robot'"):
        write_manifest(table, target, "robot", 25)
    with pytest.raises(ManifestError, match="has 25 joints, expected 20"):
        write_manifest(table, target, "folds", 20)
    dropped = table.drop_columns(["confidence"])
    with pytest.raises(ManifestError, match="missing \\['confidence'\\]"):
        validate_table(dropped, "folds")
    states = table.column("joint_state").combine_chunks()
    values = states.flatten().to_numpy().copy()
    values[0] = 7
    bad = table.set_column(
        table.schema.get_field_index("joint_state"),
        table.schema.field("joint_state"),
        pa.FixedSizeListArray.from_arrays(pa.array(values), 25),
    )
    with pytest.raises(ManifestError, match="joint_state holds values"):
        write_manifest(bad, target, "folds", 25)
    shuffled = table.take(np.arange(table.num_rows)[::-1])
    with pytest.raises(ManifestError, match="rows are not in the order"):
        validate_table(shuffled, "folds")
    assert not target.exists()


def test_parquet_bytes_are_deterministic(product):
    table = pq.read_table(_first_file(product))
    assert table_bytes(table) == table_bytes(table)
    canonical = table.cast(stage_schema("folds", 25))
    assert table_bytes(canonical) == _first_file(product).read_bytes()


def test_read_manifest_checks_the_recorded_hashes(product, tmp_path):
    import shutil

    copy = tmp_path / "copy"
    shutil.copytree(product, copy)
    path = _first_file(copy)
    table = pq.read_table(path)
    # Same rows, different bytes (another compression): the sha256 in info.json no longer matches.
    pq.write_table(table, path, compression="gzip")
    with pytest.raises(ManifestError, match="differ from the sha256"):
        read_manifest(copy)
    assert read_manifest(copy, verify=False).num_rows == read_manifest(product).num_rows
    path.unlink()
    with pytest.raises(ManifestError, match="missing"):
        read_manifest(copy)


def test_read_manifest_by_stage_and_sequence(product):
    info = load_info(product)
    names = [s["name"] for s in info["sequences"]]
    one = read_manifest(product, sequences=names[:1], columns=["sequence", "label"])
    assert one.column_names == ["sequence", "label"]
    assert set(one.column("sequence").to_pylist()) == {names[0]}
    assert read_manifest(product, "index").num_rows * 2 == read_manifest(product, "final").num_rows
    with pytest.raises(ManifestError, match="no such sequences"):
        read_manifest(product, sequences=["nope"])


def test_readable_by_pandas(product):
    df = pd.read_parquet(_first_file(product))
    assert len(df) == 20 and {"robot_q", "skeleton", "label", "fold"} <= set(df.columns)
    assert df.loc[df["augmented"], "robot_q"].map(len).eq(10).all()


def test_readable_by_duckdb(product):
    pattern = str(product / "folds" / "*.parquet")
    rows = duckdb.sql(
        f"SELECT augmented, count(*) AS n, avg(confidence) AS c FROM read_parquet('{pattern}') "
        "GROUP BY augmented ORDER BY augmented"
    ).fetchall()
    assert [(r[0], r[1]) for r in rows] == [(False, 20), (True, 20)]
    assert rows[0][2] == pytest.approx(1.0)
    q = duckdb.sql(f"SELECT robot_q[1] FROM read_parquet('{pattern}') WHERE augmented").fetchall()
    assert len(q) == 20 and all(isinstance(v[0], float) for v in q)


def test_atomic_writes_leave_nothing_half_written(tmp_path):
    target = tmp_path / "f.bin"
    atomic_write_bytes(target, b"old")

    with pytest.raises(TypeError):
        atomic_write_bytes(target, object())  # fails inside the write
    assert target.read_bytes() == b"old"
    assert [p.name for p in tmp_path.iterdir()] == ["f.bin"]
    (tmp_path / ".f.bin.abc.tmp").write_bytes(b"left by a killed job")
    assert remove_stale_temporaries(tmp_path) == 1
    assert hashlib.sha256(target.read_bytes()).hexdigest()


def test_unit_names_are_reversible_and_safe():
    for name in ("office/data_01-01-01", "s01_e01", "a b/c%d", ".hidden", "kitchen1/x"):
        unit = unit_name(name)
        assert "/" not in unit and not unit.startswith(".")
        assert sequence_name(unit) == name


def test_manifest_info_types_the_product_and_round_trips(product, tmp_path):
    info = ManifestInfo.load(product)
    assert info.raw == load_info(product) and info.path == product / INFO_FILE
    reader = get_reader(info.reader, info.root, **info.reader_params)
    assert (info.dataset, info.reader, info.fps) == ("watchnpatch", "watchnpatch", reader.fps)
    assert info.camera.colour == reader.colour_camera and info.camera.depth == reader.depth_camera
    assert info.camera.depth_to_colour == tuple(reader.depth_to_colour)
    assert info.joint_set.joints == tuple(reader.joint_set.joints)
    assert info.joint_set.hand_joints == tuple(reader.joint_set.hand_joints)
    assert info.joint_set.occluded_threshold == reader.joint_set.occluded_threshold
    assert info.robot.joint_names == tuple(load_fetch().joint_names)
    assert info.occlusion == OcclusionParams()  # the job ran with the defaults
    assert info.action_kinds == ActionKinds.load("watchnpatch")
    assert set(info.stages) == {"index", "robot", "occlusion", "folds"}
    assert info.folds.assignment == {e.name: e.fold for e in info.sequences}
    for entry in info.sequences:
        for stage, record in entry.files.items():
            assert record.path == f"{stage}/{unit_name(entry.name)}.parquet"
            assert hashlib.sha256((product / record.path).read_bytes()).hexdigest() == record.sha256
    # Rewriting what was read gives the file back byte for byte, and reads back equal.
    write_info(tmp_path, info.raw)
    assert (tmp_path / INFO_FILE).read_bytes() == (product / INFO_FILE).read_bytes()
    assert ManifestInfo.load(tmp_path) == info


@pytest.mark.parametrize(
    ("edit", "problem"),
    [
        (lambda i: i["camera"]["colour"].pop("fx"), "missing key 'camera.colour.fx'"),
        (lambda i: i.update(fps="fast"), "key 'fps' is str, not float"),
        (lambda i: i["stages"]["occlusion"]["params"]["occlusion"].update(radius=None),
         "key 'stages.occlusion.params.occlusion.radius' is null, not int"),
        (lambda i: i["sequences"][1]["files"]["folds"].update(sha256=3),
         "key 'sequences[1].files.folds.sha256' is int, not str"),
        (lambda i: i["joint_set"]["bones"].__setitem__(0, [1]),
         "key 'joint_set.bones[0]' is not a pair of joint indices"),
    ],
)  # fmt: skip
def test_a_malformed_info_names_the_file_and_the_key(product, tmp_path, edit, problem):
    info = load_info(product)
    edit(info)
    write_info(tmp_path, info)
    with pytest.raises(ManifestError, match=re.escape(problem)) as error:
        ManifestInfo.load(tmp_path)
    assert error.value.where == str(tmp_path / INFO_FILE)


def test_the_probe_from_info_sees_what_the_labels_saw(product):
    info = ManifestInfo.load(product)
    probe = OcclusionProbe.from_info(info)
    assert probe.camera == info.camera.colour
    assert probe.renderer.camera_stream == info.robot.camera_stream
    table = read_manifest(product, sequences=[info.sequences[0].name])
    table = table.filter(table.column("augmented"))
    n = info.joint_set.n_joints
    skeleton = np.array(table.column("skeleton").to_pylist(), dtype=np.float64).reshape(-1, n, 3)
    q = np.array(table.column("robot_q").to_pylist(), dtype=np.float64)
    stored = np.array(table.column("joint_state").to_pylist(), dtype=np.int8)
    assert np.array_equal(probe.augmented(q, skeleton), stored)


def test_the_probe_remembers_layers_without_changing_a_state(product):
    """Held configurations are drawn once; states equal a fresh render of every frame, also
    once more configurations than the probe keeps have gone by."""
    info = ManifestInfo.load(product)
    probe = OcclusionProbe.from_info(info)
    table = read_manifest(product, sequences=[info.sequences[0].name])
    table = table.filter(table.column("augmented"))
    n = info.joint_set.n_joints
    skeleton = np.array(table.column("skeleton").to_pylist(), dtype=np.float64).reshape(-1, n, 3)
    q = np.array(table.column("robot_q").to_pylist(), dtype=np.float64)
    rng = np.random.default_rng(4)
    pick = rng.integers(0, len(q), 60)
    q_frames = np.repeat(q[pick], 2, axis=0)  # each configuration held over two frames
    q_frames[1::7, 3:] += rng.uniform(-0.3, 0.3, (len(q_frames[1::7]), 7))  # and new ones
    frames = skeleton[rng.integers(0, len(skeleton), len(q_frames))]
    fresh = np.array([
        joint_occlusion(probe.renderer.render_layer(qt, probe.camera), st, None, probe.radius,
                        probe.margin)
        for qt, st in zip(q_frames, frames, strict=True)
    ])  # fmt: skip
    calls = []
    draw = probe.renderer.render_layer
    probe.renderer.render_layer = lambda qt, camera: calls.append(1) or draw(qt, camera)
    assert np.array_equal(probe.augmented(q_frames, frames), fresh)
    assert np.array_equal(probe.augmented(q_frames[::-1], frames[::-1]), fresh[::-1])
    assert len(np.unique(q_frames, axis=0)) < len(calls) < 2 * len(q_frames)
