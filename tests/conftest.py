import os
from pathlib import Path

import pytest

os.environ.setdefault("HF_HUB_OFFLINE", "1")
os.environ.setdefault("HF_DATASETS_OFFLINE", "1")

ROOT = Path(__file__).resolve().parents[1]
TRAIN_OBJECTS = ROOT / "configs" / "objects" / "train.yaml"
TEST_OBJECTS = ROOT / "configs" / "objects" / "test.yaml"


@pytest.fixture(scope="session")
def train_catalog():
    from graspcycle.collectors.catalog import load_catalog

    return load_catalog(TRAIN_OBJECTS)
