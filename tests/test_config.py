"""RunConfig: the contract the loop uses (rewarder_options, optimizer_options)."""

from coil.experiment.config import RunConfig, apply_overrides


def test_rewarder_options_default_has_no_seed_device_or_batch_size():
    kw = RunConfig().rewarder_options()
    assert kw == {"use_transitions": False, "normalize_features": False, "reward_scale": 1.0}


def test_rewarder_options_carry_batch_size_and_method_specific_settings():
    config = apply_overrides(
        RunConfig(method="coil-gail"),
        {"rewarder.batch_size": "256", "rewarder.extra.dropout": "0.1"},
    )
    kw = config.rewarder_options()
    assert kw["batch_size"] == 256 and kw["dropout"] == 0.1
    assert "seed" not in kw and "device" not in kw


def test_optimizer_options_are_a_fresh_dict():
    config = apply_overrides(RunConfig(), {"optimizer.window": "30"})
    kw = config.optimizer_options()
    assert kw == {"window": 30}
    kw["window"] = 1
    assert config.optimizer_options() == {"window": 30}
