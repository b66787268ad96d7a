"""RunConfig: typed sections, old config.json files, overrides, --help, the loop's contract."""

import dataclasses
import json
from pathlib import Path

import pytest

import coil.config as config_module
from coil.config import RunConfig, apply_overrides
from coil.errors import ConfigError

RESULTS = Path(__file__).resolve().parents[1] / "docs" / "results"


# ------------------------------------------------------------------------------ the contract
def test_rewarder_options_default_has_no_seed_device_or_batch_size():
    kw = RunConfig().rewarder_options()
    assert {"use_transitions": False, "normalize_features": False, "reward_scale": 1.0}.items() <= (
        kw.items()
    )
    assert not {"seed", "device", "batch_size", "vae_scaler"} & set(kw)


def test_rewarder_options_carry_batch_size_and_the_selected_rewarders_section():
    config = RunConfig(method="coil-gail").with_overrides(
        {"rewarder.batch_size": "256", "gail.dropout": "0.1", "sail.lr": "1.0"}
    )
    kw = config.rewarder_options()
    assert kw["batch_size"] == 256 and kw["dropout"] == 0.1 and kw["lr"] == 3e-4
    assert "seed" not in kw and "device" not in kw


def test_optimizer_options_are_the_selected_optimisers_section_and_a_fresh_dict():
    config = RunConfig().with_overrides({"bo.window": "30", "cmaes.popsize": 7})
    kw = config.optimizer_options()
    assert kw["window"] == 30 and "popsize" not in kw
    kw["window"] = 1
    assert config.optimizer_options()["window"] == 30
    assert RunConfig(method="sail").optimizer_options() == {}  # "fixed" has no options


def test_sections_match_the_components_defaults():
    """Each optimiser section is its constructor's options, each rewarder's its config's."""
    import inspect

    from coil.imitation.base import _REGISTRY
    from coil.morpho import OPTIMIZERS

    for name, section in config_module.optimizer_sections().items():
        params = inspect.signature(OPTIMIZERS[name]).parameters
        for f in dataclasses.fields(section):
            assert params[f.name].default == f.default, (name, f.name)
    for name, section in config_module.rewarder_sections().items():
        own = _REGISTRY[name].config_cls()
        for f in dataclasses.fields(section):
            assert getattr(own, f.name) == f.default, (name, f.name)
    assert {"bo", "cmaes", "hillclimb", "qfunction", "gail", "sail", "pwil"} <= {
        f.name for f in dataclasses.fields(RunConfig)
    }


# ------------------------------------------------------------------------------ old files
def test_old_format_config_json_loads_onto_the_typed_sections(tmp_path):
    old = {
        "method": "coil",
        "rewarder": {"batch_size": 32, "updates_per_step": 2, "extra": {"hidden": [16, 16]}},
        "optimizer": {"num_restarts": 4, "raw_samples": 128},
    }
    (tmp_path / "config.json").write_text(json.dumps(old))
    config = RunConfig.load(tmp_path / "config.json")
    assert config.sail.hidden == (16, 16) and config.gail.hidden == (200, 200, 200)
    assert (config.bo.num_restarts, config.bo.raw_samples) == (4, 128)
    assert (config.rewarder.batch_size, config.rewarder.updates_per_step) == (32, 2)
    assert config.rewarder_options()["hidden"] == (16, 16)
    assert config.optimizer_options()["raw_samples"] == 128
    saved = config.to_dict()
    assert "optimizer" not in saved and "extra" not in saved["rewarder"]


@pytest.mark.parametrize(
    "path", sorted(RESULTS.rglob("config.json")), ids=lambda p: str(p.parent.relative_to(RESULTS))
)
def test_committed_results_configs_load(path):
    raw = json.loads(path.read_text())
    config = RunConfig.load(path)
    assert config.method == raw["method"] and config.seed == raw["seed"]
    for key, value in raw.get("optimizer", {}).items():
        assert config.optimizer_options()[key] == value
    for key, value in raw.get("rewarder", {}).get("extra", {}).items():
        got = config.rewarder_options()[key]
        assert (list(got) if isinstance(got, tuple) else got) == value


def test_old_format_unknown_optimizer_option_lists_the_valid_ones():
    with pytest.raises(ConfigError, match=r"optimizer\.bogus .*'bo' optimiser; valid: beta"):
        RunConfig.from_dict({"optimizer": {"bogus": 1}})
    with pytest.raises(ConfigError, match=r"extra\.nope .*'sail' rewarder; valid: hidden"):
        RunConfig().with_overrides({"rewarder.extra.nope": "1"})


# ------------------------------------------------------------------------------ overrides
def test_unknown_nested_key_lists_the_valid_keys():
    with pytest.raises(ConfigError) as err:
        RunConfig().with_overrides({"bo.windw": "30"})
    message = str(err.value)
    assert "\n" not in message
    assert "unknown configuration key 'bo.windw'" in message
    assert "bo.window" in message and "gail.dropout" in message and "sac.batch_size" in message


def test_wrong_type_is_one_line_naming_key_type_and_value():
    with pytest.raises(ConfigError, match=r"^gail\.dropout: expected float, got 'lots'$"):
        RunConfig().with_overrides({"gail.dropout": "lots"})
    with pytest.raises(ConfigError, match=r"^bo\.fit_maxiter: expected int or none"):
        RunConfig().with_overrides({"bo.fit_maxiter": "x"})


def test_overrides_make_a_new_config_and_leave_the_original_unchanged():
    original = RunConfig()
    before = original.to_dict()
    new = original.with_overrides(
        {"bo.window": "30", "gail.dropout": "0.1", "sac.batch_size": 256, "seed": "4"}
    )
    assert new is not original and original.to_dict() == before
    assert (new.bo.window, new.gail.dropout, new.sac.batch_size, new.seed) == (30, 0.1, 256, 4)
    assert new.sac is not original.sac
    replaced = original.replace(seed=9)
    assert replaced.seed == 9 and original.seed == 0


def test_cli_spellings_of_values():
    config = RunConfig().with_overrides(
        {
            "sac.hidden_sizes": "(64, 64)",
            "schedule.total_steps": "100_000",
            "schedule.max_episode_steps": "none",
            "rewarder.use_transitions": "yes",
            "sail.betas": "0.1,0.2",
        }
    )
    assert config.sac.hidden_sizes == (64, 64) and config.schedule.total_steps == 100_000
    assert config.schedule.max_episode_steps is None and config.rewarder.use_transitions is True
    assert config.sail.betas == (0.1, 0.2)


def test_a_component_configs_own_check_is_a_config_error():
    with pytest.raises(ConfigError, match="gail: dropout must be in"):
        RunConfig(method="gail").with_overrides({"gail.dropout": "1.5"}).validate(False)


def test_apply_overrides_returns_the_new_config_and_keeps_the_old_in_place_behaviour():
    config = RunConfig()
    new = apply_overrides(config, {"bo.window": 30})
    assert new.bo.window == 30 and new is not config
    assert config.bo.window == (200 if config_module.FROZEN else 30)


def test_run_config_is_frozen():
    config = RunConfig()
    with pytest.raises(dataclasses.FrozenInstanceError):
        config.seed = 3
    with pytest.raises(dataclasses.FrozenInstanceError):
        config.schedule.total_steps = 3


def test_component_sections_are_frozen():
    config = RunConfig()
    with pytest.raises(dataclasses.FrozenInstanceError):
        config.bo.window = 3
    with pytest.raises(dataclasses.FrozenInstanceError):
        config.gail.dropout = 0.0


# ------------------------------------------------------------------------------ files
def test_saved_config_round_trips(tmp_path):
    config = RunConfig(method="coil-cmaes").with_overrides(
        {"cmaes.popsize": 8, "sac.hidden_sizes": "32,32", "pwil.alpha": "2", "device": "cpu"}
    )
    config.save(tmp_path / "config.json")
    assert RunConfig.load(tmp_path / "config.json") == config


def test_toml_config_file(tmp_path):
    (tmp_path / "c.toml").write_text('method = "coil-gail"\n[gail]\ndropout = 0.25\n')
    config = RunConfig.load(tmp_path / "c.toml")
    assert config.method == "coil-gail" and config.gail.dropout == 0.25


def test_demo_config_is_todays_main_job():
    from coil.config.presets import demo_config

    config = demo_config()
    assert (config.schedule.total_steps, config.sac.batch_size, config.sac.hidden_sizes) == (
        12_000,
        256,
        (128, 128),
    )
    assert config.rewarder_options()["batch_size"] == 256
    kw = config.optimizer_options()
    assert (kw["num_restarts"], kw["raw_samples"], kw["window"]) == (4, 128, 200)
    assert demo_config(method="sail").optimizer_options() == {}


# ------------------------------------------------------------------------------ --help
def test_train_help_shows_settings_with_their_docstrings(capsys):
    from coil.cli import build_parser

    with pytest.raises(SystemExit):
        build_parser().parse_args(["train", "--help"])
    out = capsys.readouterr().out
    assert "--set KEY=VALUE" in out
    # descriptions come from the components' docstrings (BO's Args:, SACConfig's Attributes:)
    assert "bo.window=INT" in out and "most recent history points the GP is fitted on" in out
    assert "schedule.random_action_steps=INT" in out
    assert "gail.dropout=FLOAT" in out
