"""Bad input: one line on stderr, exit code 2, no traceback."""

import subprocess
import sys

import pytest

BAD_CATALOGS = {
    "unknown shape": ("objects:\n  - {name: a, shape: sphere, size: [0.1]}\n", "unknown shape"),
    "missing urdf": ("objects:\n  - {name: a, shape: urdf, path: nowhere/thing.urdf}\n",
                     "URDF file not found"),
    "negative size": ("objects:\n  - {name: a, shape: box, size: [0.1, -0.03, 0.03]}\n",
                      "sizes must be positive"),
    "unknown key": ("objects:\n  - {name: a, shape: box, size: [0.1, 0.03, 0.03], colour: 1}\n",
                    "unknown key"),
}


def graspcycle(*args):
    return subprocess.run([sys.executable, "-m", "graspcycle.cli", *args], capture_output=True,
                          text=True, timeout=120)


def assert_one_line_error(result, fragment):
    assert result.returncode == 2, result.stderr
    lines = [line for line in result.stderr.splitlines() if line.strip()]
    assert len(lines) == 1, result.stderr
    assert fragment in lines[0]
    assert "Traceback" not in result.stderr


@pytest.mark.parametrize("case", sorted(BAD_CATALOGS))
def test_bad_catalog(tmp_path, case):
    text, fragment = BAD_CATALOGS[case]
    path = tmp_path / "objects.yaml"
    path.write_text(text)
    assert_one_line_error(graspcycle("sim-check", "--attempts", "1", "--objects", str(path)),
                          fragment)


def test_unsupported_action_count():
    result = graspcycle("sim-check", "--actions", "7")
    assert_one_line_error(result, "unsupported number of actions")


@pytest.mark.parametrize("size", ["800x600", "10x10", "big"])
def test_camera_size_out_of_range(size):
    result = graspcycle("sim-check", "--camera", size)
    assert_one_line_error(result, "camera size")
