"""What a learning step logs for the rewarder when it makes several updates per step."""

import csv

import pytest
from helpers import EPISODE, tiny_config

from coil.demos.format import Demonstrations
from coil.train.loop import CoImitation


def test_several_rewarder_updates_per_step_log_the_mean_of_their_statistics(gait_demos, tmp_path):
    """With ``rewarder.updates_per_step = 2`` the losses row holds, per key, the mean of both
    updates' statistics at the step the losses were read (every 100th), not the last update's."""
    config = tiny_config("gail", steps=3 * EPISODE).with_overrides({"rewarder.updates_per_step": 2})
    run = CoImitation(config, tmp_path / "run", Demonstrations.load(gait_demos), progress=False)
    seen: dict[int, list[dict[str, float]]] = {}
    update = run.rewarder.update

    def recording_update(*args, **kwargs):
        info = update(*args, **kwargs)
        seen.setdefault(run.state.steps, []).append(dict(info))
        return info

    run.rewarder.update = recording_update
    run.run()
    with (tmp_path / "run" / "losses.csv").open() as f:
        rows = list(csv.DictReader(f))
    assert rows, "no losses were logged"
    read = seen[100]  # the one step whose losses this run logs (steps % 100 == 0)
    assert len(read) == 2
    # the two updates differ by more than the file's 6 significant digits, in some key at least
    assert any(read[0][k] != pytest.approx(read[1][k], rel=1e-4) for k in read[0]), read
    for key in read[0]:
        mean = (read[0][key] + read[1][key]) / 2
        assert float(rows[-1][f"rewarder_{key}"]) == pytest.approx(mean, rel=1e-5, abs=1e-7), key
