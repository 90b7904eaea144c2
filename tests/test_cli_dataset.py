"""`graspcycle dataset ...` through the CLI (in process, typer's runner) on real datasets."""

import json

import pytest
from typer.testing import CliRunner

from graspcycle.cli import app
from graspcycle.datasets.meta import make_meta
from graspcycle.datasets.synthetic import synthetic_records
from graspcycle.datasets.writer import write_attempts

runner = CliRunner()


def invoke(*args):
    return runner.invoke(app, [str(a) for a in args])


@pytest.fixture()
def dataset(tmp_path):
    root = tmp_path / "attempts"
    write_attempts(root, synthetic_records(12, seed=1, crop_size=32),
                   meta=make_meta(12, behaviour_policy="random"), crop_size=32)
    return root


def test_info_validate_tag_log_diff(dataset, tmp_path):
    info = invoke("dataset", "info", dataset)
    assert info.exit_code == 0 and "12 attempts" in info.output
    assert invoke("dataset", "validate", dataset).exit_code == 0
    assert invoke("dataset", "tag", dataset, "v1", "-m", "first").exit_code == 0
    log = invoke("dataset", "log", dataset)
    assert "v1" in log.output and "first" in log.output
    duplicate = invoke("dataset", "tag", dataset, "v1")
    assert duplicate.exit_code == 2 and "v1" in duplicate.output
    split = invoke("dataset", "split", dataset, "--out", tmp_path / "split", "--fraction", "0.5")
    assert split.exit_code == 0, split.output
    diff = invoke("dataset", "diff", dataset, tmp_path / "split" / "train")
    assert diff.exit_code == 0
    assert len(json.loads(diff.output)["removed"]) == 6


def test_export_import_and_a_broken_dataset(dataset, tmp_path):
    archive = tmp_path / "attempts.tar.gz"
    assert invoke("dataset", "export", dataset, archive).exit_code == 0
    copy = invoke("dataset", "import", archive, "--out", tmp_path / "copy")
    assert copy.exit_code == 0, copy.output
    (dataset / "meta" / "info.json").unlink()
    broken = invoke("dataset", "validate", dataset)
    assert broken.exit_code != 0


def test_missing_dataset_is_one_line(tmp_path):
    result = invoke("dataset", "info", tmp_path / "nowhere")
    assert result.exit_code == 2
    assert "no LeRobot dataset" in result.output
