"""torch's thread count is process-wide, so coil sets it in one place
(:func:`coil.config.device.apply_threads`), called by entry points only: building an agent or a
loop leaves the caller's threads as they were."""

import re
from pathlib import Path

import pytest
import torch
from helpers import tiny_config

from coil.config import RunConfig, run_threads
from coil.config.device import apply_threads
from coil.demos.format import Demonstrations
from coil.rl import SAC, SACConfig
from coil.train.loop import CoImitation

COIL = Path(__file__).resolve().parents[1] / "coil"


@pytest.fixture
def threads_restored():
    before = torch.get_num_threads()
    yield before
    torch.set_num_threads(before)


def test_only_apply_threads_sets_torchs_thread_count():
    calls = [
        f"{path.relative_to(COIL)}:{n}"
        for path in sorted(COIL.rglob("*.py"))
        for n, line in enumerate(path.read_text().splitlines(), 1)
        if re.search(r"\bset_num_(interop_)?threads\(", line)
    ]
    assert [call.split(":")[0] for call in calls] == ["config/device.py"], calls


def test_building_an_agent_leaves_the_threads_alone(threads_restored):
    before = threads_restored
    SAC(3, 2, 1, SACConfig(hidden_sizes=(8,), num_threads=before + 1, seed=0))
    assert torch.get_num_threads() == before


def test_building_a_loop_leaves_the_threads_alone(threads_restored, gait_demos, tmp_path):
    before = threads_restored
    config = tiny_config("gail").with_overrides({"threads": 2 if before == 1 else 1})
    CoImitation(config, tmp_path / "run", Demonstrations.load(gait_demos), progress=False)
    assert torch.get_num_threads() == before


def test_apply_threads_sets_them_and_none_leaves_them(threads_restored):
    apply_threads(2)
    assert torch.get_num_threads() == 2
    apply_threads(None)
    assert torch.get_num_threads() == 2


@pytest.mark.parametrize(
    ("overrides", "expected"),
    [
        ({}, 1),  # threads = 1, the default
        ({"threads": None}, None),
        ({"threads": 2, "device": "cuda"}, None),  # threads are a CPU setting
        ({"sac.num_threads": 2}, 2),  # the agent's own setting wins, on any device
        ({"sac.num_threads": 2, "device": "cuda"}, 2),
    ],
)
def test_run_threads_reads_the_settings_the_loop_and_its_agent_applied(overrides, expected):
    assert run_threads(RunConfig().with_overrides(overrides)) == expected
