"""LeRobot's tools on graspcycle datasets, validation of damaged datasets, versions, sharing."""

import io
import json
import shutil
import tarfile

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest
from lerobot.datasets import dataset_tools
from lerobot.datasets.lerobot_dataset import LeRobotDataset

from graspcycle.datasets.calibration import CalibrationWriter, load_calibration
from graspcycle.datasets.meta import make_meta
from graspcycle.datasets.sharing import export_version, import_archive, pull_dataset, push_dataset
from graspcycle.datasets.synthetic import synthetic_records
from graspcycle.datasets.tools import dataset_info, delete_episodes, merge_datasets, split_dataset
from graspcycle.datasets.validate import validate_dataset
from graspcycle.datasets.versions import diff_datasets, fingerprint, tag_version, version_log
from graspcycle.datasets.writer import write_attempts
from graspcycle.errors import GraspcycleError

CROP = 32
DATA_FILE = "data/chunk-000/file-000.parquet"


@pytest.fixture(scope="module")
def small(tmp_path_factory):
    root = tmp_path_factory.mktemp("small") / "ds"
    write_attempts(
        root, synthetic_records(10, seed=5, crop_size=CROP), meta=make_meta(12), crop_size=CROP
    )
    return root


def _copy(small, tmp_path, name="copy"):
    return shutil.copytree(small, tmp_path / name)


def test_lerobot_tools_on_a_graspcycle_dataset(small, tmp_path):
    source = LeRobotDataset("local/ds", root=small)
    deleted = dataset_tools.delete_episodes(source, [1, 3], output_dir=tmp_path / "del")
    splits = dataset_tools.split_dataset(source, {"a": [0, 2, 4], "b": [5, 6]}, tmp_path / "sp")
    merged = dataset_tools.merge_datasets([splits["a"], splits["b"]], "local/m", tmp_path / "m")
    for result, n in ((deleted, 8), (splits["a"], 3), (merged, 5)):
        shutil.copy(small / "meta/graspcycle.json", result.root / "meta/graspcycle.json")
        assert validate_dataset(result.root) == [] and result.num_episodes == n


def test_graspcycle_tools(small, tmp_path):
    kept = delete_episodes(small, [0, 9], tmp_path / "kept")
    assert dataset_info(kept)["attempts"] == 8
    splits = split_dataset(small, tmp_path / "split", fraction=0.7, seed=1)
    assert [dataset_info(p)["episodes"] for p in splits.values()] == [7, 3]
    by_object = split_dataset(small, tmp_path / "obj", by_object=["rod"])
    assert set(dataset_info(by_object["test"])["per_object"]) == {"rod"}
    with pytest.raises(GraspcycleError, match="attempt.index 1 is in both"):
        merge_datasets([small, kept], tmp_path / "dup")
    other = write_attempts(
        tmp_path / "other",
        synthetic_records(3, crop_size=CROP, start=100),
        meta=make_meta(12),
        crop_size=CROP,
    )
    merged = merge_datasets([small, other], tmp_path / "merged")
    info = dataset_info(merged)
    assert info["attempts"] == 13 and sum(v["attempts"] for v in info["per_action"].values()) == 13
    assert not list(tmp_path.glob(".tmp-*"))


def _rewrite(path, transform):
    table = pq.read_table(path)
    pq.write_table(transform(table), path)


def test_validate_reports_each_damage_in_one_line(small, tmp_path):
    truncated = _copy(small, tmp_path, "truncated")
    data = (truncated / DATA_FILE).read_bytes()
    (truncated / DATA_FILE).write_bytes(data[: len(data) // 2])
    missing_column = _copy(small, tmp_path, "column")
    _rewrite(missing_column / DATA_FILE, lambda t: t.drop_columns(["object.pose"]))
    missing_meta = _copy(small, tmp_path, "meta")
    (missing_meta / "meta/stats.json").unlink()
    gap = _copy(small, tmp_path, "gap")

    def shift(table):
        episodes = table.column("episode_index").to_numpy().copy()
        episodes[episodes >= 4] += 1
        return table.set_column(
            table.schema.get_field_index("episode_index"), "episode_index", pa.array(episodes)
        )

    _rewrite(gap / DATA_FILE, shift)
    expectations = {
        truncated: "unreadable parquet",
        missing_column: "missing column(s) object.pose",
        missing_meta: "missing meta file meta/stats.json",
        gap: "episode indices have a gap: missing 4",
    }
    for root, expected in expectations.items():
        problems = validate_dataset(root)
        assert any(expected in p for p in problems), (expected, problems)
        assert all("\n" not in p for p in problems)


def test_versions_and_diff(small, tmp_path):
    root = _copy(small, tmp_path)
    first = tag_version(root, "v1", "first cut")
    assert first["counts"]["frames"] == 10 and first["parent"] is None
    with pytest.raises(GraspcycleError, match="already exists"):
        tag_version(root, "v1")
    smaller = delete_episodes(root, [2], tmp_path / "smaller")
    diff = diff_datasets(root, smaller)
    assert diff["removed"] == [2] and diff["added"] == []
    tag_version(smaller, "v1")
    assert diff_datasets(f"{smaller}@v1", root)["added"] == [2]  # v1 is still the live data
    (root / "meta/tasks.parquet").touch()
    shutil.rmtree(root / "data")
    shutil.copytree(smaller / "data", root / "data")
    assert fingerprint(root) != first["fingerprint"]
    tag_version(root, "v2", "episode 2 removed")
    assert [e["parent"] for e in version_log(root)] == [None, "v1"]
    counts_only = diff_datasets(f"{root}@v1", f"{root}@v2")
    assert counts_only["added"] is None and "recorded counts" in counts_only["note"]
    assert sum(counts_only["action_histogram"]["a"]) == 10


def test_export_import_and_corrupt_archive(small, tmp_path):
    root = _copy(small, tmp_path)
    tag_version(root, "v1")
    archive = export_version(root, tmp_path / "v1.tar.gz", version="v1")
    imported = import_archive(archive, tmp_path / "imported")
    assert fingerprint(imported) == fingerprint(root) and validate_dataset(imported) == []
    corrupt = tmp_path / "corrupt.tar.gz"
    with tarfile.open(archive) as src, tarfile.open(corrupt, "w:gz") as dst:
        for member in src.getmembers():
            data = src.extractfile(member).read()
            if member.name == f"dataset/{DATA_FILE}":
                data = data[:-10] + b"0123456789"
            member.size = len(data)
            dst.addfile(member, io.BytesIO(data))
    with pytest.raises(GraspcycleError, match=f"{DATA_FILE} is corrupt"):
        import_archive(corrupt, tmp_path / "bad")
    assert not (tmp_path / "bad").exists()


def test_hub_unreachable_is_one_line(small, tmp_path, monkeypatch):
    root = _copy(small, tmp_path)
    tag_version(root, "v1")
    monkeypatch.setenv("HF_TOKEN", "hf_dummy")
    for call in (
        lambda: push_dataset(root, "me/grasps", "v1", timeout=2),
        lambda: pull_dataset("me/grasps", "v1", tmp_path / "pulled", timeout=2),
    ):
        with pytest.raises(GraspcycleError, match="cannot reach the hub") as info:
            call()
        assert "\n" not in str(info.value)
    assert not (tmp_path / "pulled").exists()


def test_calibration_round_trip(tmp_path):
    rng = np.random.default_rng(0)
    points = rng.uniform(0, 1, (25, 6))
    with CalibrationWriter(tmp_path / "cal", meta={"seed": 0}) as writer:
        for p in points:
            writer.add(p[:3], p[3:])
    centroid, ee = load_calibration(tmp_path / "cal")
    assert centroid.dtype == np.float64 and centroid.shape == (25, 3)
    np.testing.assert_allclose(ee, points[:, 3:].astype(np.float32))
    assert validate_dataset(tmp_path / "cal") == []
    assert json.loads((tmp_path / "cal/meta/graspcycle.json").read_text())["kind"] == "calibration"
