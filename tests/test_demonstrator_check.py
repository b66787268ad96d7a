"""The demonstrator's own policy driving the imitator (issue 16's check of the problem itself)."""

from __future__ import annotations

import numpy as np
import pytest

from coil.envs.registration import make
from coil.reproduce.demonstrator_check import (
    DemonstratorOnImitator,
    demonstrator_body_on_imitator,
    demonstrator_on_imitator,
)


class RecordingPolicy:
    """Returns a fixed action and keeps the observation it was given."""

    def __init__(self, action: np.ndarray) -> None:
        self.action, self.seen = action, None

    def act(self, obs: np.ndarray, deterministic: bool = False) -> np.ndarray:
        self.seen = obs
        return self.action


def test_observation_and_actions_map_by_joint_name():
    """The cheetah2 policy sees exactly the observation cheetah2 would give in the same joint
    state, and its actions reach the actuators of the same names; the shins get none."""
    two, three = make("coil/Cheetah2-v0").unwrapped, make("coil/Cheetah3-v0").unwrapped
    rng = np.random.default_rng(0)
    names3 = [three.model.joint(j).name for j in range(three.model.njnt)]
    qpos3, qvel3 = rng.normal(size=three.model.nq), rng.normal(size=three.model.nv)
    three.set_state(qpos3, qvel3)
    idx = [names3.index(two.model.joint(j).name) for j in range(two.model.njnt)]
    two.set_state(qpos3[idx], qvel3[idx])
    policy = RecordingPolicy(np.array([0.1, 0.2, 0.3, 0.4]))
    act = DemonstratorOnImitator(policy, two.model, three.model)
    action = act(three._get_obs(), np.zeros(6))
    np.testing.assert_array_equal(policy.seen, two._get_obs())
    actuators = [three.model.actuator(a).name for a in range(three.model.nu)]
    assert dict(zip(actuators, action, strict=True)) == pytest.approx(
        {"bthigh": 0.1, "bshin": 0.0, "bfoot": 0.2, "fthigh": 0.3, "fshin": 0.0, "ffoot": 0.4}
    )


def test_demonstrator_body_puts_the_extra_segments_at_zero():
    xi = demonstrator_body_on_imitator(["bthigh", "bshin", "bfoot"], {"bthigh": 0.2, "bfoot": 0.1})
    np.testing.assert_allclose(xi, [0.2, 1e-6, 0.1])


def test_a_demonstrator_with_joints_the_imitator_lacks_is_refused():
    two, three = make("coil/Cheetah2-v0").unwrapped, make("coil/Cheetah3-v0").unwrapped
    with pytest.raises(ValueError, match="no joint bshin, fshin"):
        DemonstratorOnImitator(RecordingPolicy(np.zeros(6)), three.model, two.model)


@pytest.mark.slow
def test_the_expert_gait_fits_the_demonstrator_body_far_better_than_the_default():
    """One episode: the shipped cheetah2 expert on the 3-segment imitator comes near the
    demonstrations with the shins at ~0 (10 episodes: 0.177, baseline 0.088) and far from them
    on the default body (0.852)."""
    result = demonstrator_on_imitator("cheetah-2to3", episodes=1)
    own = result["bodies"]["demonstrator"]["W1"]["distance_stacked"]
    default = result["bodies"]["default"]["W1"]["distance_stacked"]
    assert own < 0.3 < 0.6 < default
    assert result["bodies"]["demonstrator"]["xi"]["bshin"] == pytest.approx(1e-6)
