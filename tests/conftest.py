import os
from pathlib import Path

import pytest
import torch

# Tests use small networks: one thread is fastest and keeps parallel jobs from thrashing.
torch.set_num_threads(1)

os.environ.setdefault("MUJOCO_GL", "egl")

CMU_DIR = Path(__file__).resolve().parents[2] / "shared" / "data" / "cmu-mocap"


@pytest.fixture
def cmu_dir() -> Path:
    if not CMU_DIR.is_dir():
        pytest.skip(f"CMU mocap files not found at {CMU_DIR}")
    return CMU_DIR
