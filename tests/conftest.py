import copy
from pathlib import Path

import pytest
import yaml

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="session")
def test_config():
    return yaml.safe_load((ROOT / "configs" / "test.yaml").read_text())


@pytest.fixture(scope="session")
def world_dir(tmp_path_factory, test_config):
    """The tiny test world, written once through the library."""
    from panogenpp.world import plan, write_annotations, write_scan

    out = tmp_path_factory.mktemp("world")
    cfg = copy.deepcopy(test_config)
    for entry in plan(cfg["seed"], cfg["world"]):
        write_scan(cfg["seed"], cfg["world"], entry, out, progress=False)
    write_annotations(cfg["seed"], cfg["world"], out)
    return out
