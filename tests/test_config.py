"""RunConfig: typed sections, old config.json files, overrides, --help, the loop's contract."""

import dataclasses
import inspect
import json
import subprocess
import types
import typing
from pathlib import Path

import pytest

from coil.config import OPTIMIZER_SECTIONS, REWARDER_SECTIONS, RunConfig, settings_help
from coil.config.keys import flatten, get, settings
from coil.config.migrate import migrate
from coil.errors import ConfigError
from coil.imitation import REWARDERS, RewarderConfig
from coil.morpho import OPTIMIZERS

ROOT = Path(__file__).resolve().parents[1]
COMPONENTS = set(REWARDER_SECTIONS) | set(OPTIMIZER_SECTIONS)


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


def _plain(hint) -> bool:
    """A type a JSON file and ``--set`` can spell: bool/int/float/str, optional, or tuples."""
    if hint in (bool, int, float, str):
        return True
    origin, args = typing.get_origin(hint), typing.get_args(hint)
    if origin in (typing.Union, types.UnionType):
        rest = [a for a in args if a is not type(None)]
        return len(rest) == 1 and _plain(rest[0])
    return origin is tuple and all(a is Ellipsis or a in (bool, int, float, str) for a in args)


def _rewarder_options(name: str) -> dict:
    """A registered rewarder's own options: its config's plain fields, less the shared and the
    prior's ones, as ``{name: (type, default)}``."""
    config_cls = REWARDERS[name].config_cls
    hints, default = typing.get_type_hints(config_cls), config_cls()
    owned = {f.name for f in dataclasses.fields(RewarderConfig)} | {"vae_scaler"}
    return {
        f.name: (hints[f.name], getattr(default, f.name))
        for f in dataclasses.fields(config_cls)
        if f.name not in owned and _plain(hints[f.name])
    }


def _optimizer_options(name: str) -> dict:
    """A registered optimiser's keyword options the run does not supply, as above."""
    cls = OPTIMIZERS[name]
    hints = typing.get_type_hints(cls.__init__)
    return {
        p.name: (hints[p.name], p.default)
        for p in inspect.signature(cls).parameters.values()
        if p.name not in ("space", "seed", "device")
        and p.default is not p.empty
        and _plain(hints.get(p.name))
    }


def _section_options(section: type) -> dict:
    hints = typing.get_type_hints(section)
    return {f.name: (hints[f.name], f.default) for f in dataclasses.fields(section)}


def test_sections_cover_the_registries_option_for_option():
    """Every registered component with options has a declared section holding exactly them,
    with the component's types and defaults (a new option needs its line in components.py)."""
    for sections, registry, options in (
        (REWARDER_SECTIONS, REWARDERS, _rewarder_options),
        (OPTIMIZER_SECTIONS, OPTIMIZERS, _optimizer_options),
    ):
        with_options = {name for name in registry if options(name)}
        assert set(sections) == with_options
        for name, section in sections.items():
            assert _section_options(section) == options(name), name
    every = {**REWARDER_SECTIONS, **OPTIMIZER_SECTIONS}
    fields = {f.name: f for f in dataclasses.fields(RunConfig)}
    for name, section in every.items():  # a declared field of RunConfig, typed by its section
        assert typing.get_type_hints(RunConfig)[name] is section
        assert fields[name].default_factory is section


def test_run_config_is_declared_in_source():
    """Editors and type checkers see the fields: RunConfig and every section are classes
    written in coil/config, not made at import."""
    from coil.config import schema

    source = inspect.getsource(schema)
    for name in [f.name for f in dataclasses.fields(RunConfig)]:
        assert f"\n    {name}: " in source, name
    for section in (*REWARDER_SECTIONS.values(), *OPTIMIZER_SECTIONS.values()):
        assert inspect.getsourcefile(section).endswith("coil/config/components.py")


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


def _committed_configs() -> list[Path]:
    try:
        out = subprocess.run(
            ["git", "ls-files", "*config.json"], cwd=ROOT, capture_output=True, text=True
        )
    except FileNotFoundError:
        return []
    return [ROOT / line for line in out.stdout.split()] if out.returncode == 0 else []


@pytest.mark.parametrize("path", _committed_configs(), ids=lambda p: str(p.relative_to(ROOT)))
def test_every_committed_config_json_loads_to_the_settings_it_holds(path):
    """Every setting the file holds (old format moved to today's keys) is the loaded config's;
    the rest are defaults. Files with every component's section load as well."""
    raw = json.loads(path.read_text())
    config = RunConfig.load(path)
    method = raw.get("method", RunConfig().method)  # a --config file may leave it out
    assert config.method == method and config.seed == raw.get("seed", 0)
    flat = flatten(migrate(raw, method, settings(RunConfig)))
    for key, value in flat.items():
        got = get(config, key)
        assert (list(got) if isinstance(got, tuple) else got) == value, key
    for key, value in raw.get("optimizer", {}).items():
        assert config.optimizer_options()[key] == value
    for key, value in raw.get("rewarder", {}).get("extra", {}).items():
        got = config.rewarder_options()[key]
        assert (list(got) if isinstance(got, tuple) else got) == value
    assert RunConfig.from_dict(config.to_dict()).to_dict() == config.to_dict()


def test_the_committed_configs_are_found():
    if not (ROOT / ".git").exists():
        pytest.skip("not a git checkout")
    assert len(_committed_configs()) >= 20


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
        {"cmaes.popsize": 8, "sac.hidden_sizes": "32,32", "sail.lr": "1e-3", "device": "cpu"}
    )
    config.save(tmp_path / "config.json")
    assert RunConfig.load(tmp_path / "config.json") == config


@pytest.mark.parametrize(
    "method, sections",
    [("coil", {"sail", "bo"}), ("sail", {"sail"}), ("gail", {"gail"}), ("coil-rs", {"sail"}),
     ("coil-pwil", {"pwil", "bo"}), ("qfunc", {"sail", "qfunction"}), ("pwil+hillclimb",
     {"pwil", "hillclimb"})],
)  # fmt: skip
def test_config_json_holds_the_methods_sections_only(method, sections):
    saved = RunConfig(method=method).with_overrides({"gail.dropout": "0.1"}).to_dict()
    assert COMPONENTS & set(saved) == sections
    assert {"schedule", "sac", "rewarder", "prior", "metric", "probe"} <= set(saved)


def test_a_config_json_with_every_section_loads_and_saves_the_methods_own(tmp_path):
    """As every config.json before this layout had (docs/results): all sections, the unused
    ones kept in memory but not written again."""
    config = RunConfig(method="sail").with_overrides({"bo.window": 30, "sail.lr": 0.001})
    full = dataclasses.asdict(config) | {"sac": config.sac.to_dict()}
    (tmp_path / "config.json").write_text(json.dumps(full))
    loaded = RunConfig.load(tmp_path / "config.json")
    assert loaded == config and loaded.bo.window == 30
    assert COMPONENTS & set(loaded.to_dict()) == {"sail"}


def test_a_fresh_sail_runs_config_json_has_its_rewarders_section_only(tmp_path, gait_demos):
    """A sail run writes its own rewarder's section and no other component's (``fixed`` has
    no options); resumed with an old-style config.json holding every section, it goes on."""
    from helpers import EPISODE, tiny_config

    from coil.cli import main
    from coil.demos.format import Demonstrations
    from coil.runs.manifest import Manifest
    from coil.train.loop import CoImitation

    run = tmp_path / "run"
    config = tiny_config("sail", 2 * EPISODE)
    CoImitation(config, run, Demonstrations.load(gait_demos), progress=False).run()
    written = json.loads((run / "config.json").read_text())
    assert COMPONENTS & set(written) == {"sail"}
    assert written["sail"]["hidden"] == [16, 16]
    full = dataclasses.asdict(config) | {"sac": config.sac.to_dict()}
    (run / "config.json").write_text(json.dumps(full, indent=2))  # as runs wrote them before
    manifest = Manifest.read(run)
    manifest.record("config.json")
    manifest.write()
    resume = ["train", "--resume", str(run), "--demos", str(gait_demos), "--no-progress"]
    assert main([*resume, "--steps", str(3 * EPISODE)]) == 0
    assert RunConfig.load(run / "config.json") == config
    with (run / "episodes.csv").open() as f:
        assert len(f.read().splitlines()) == 1 + 3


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


def test_settings_help_lists_every_key_once_with_its_default():
    lines = settings_help().splitlines()[1:]
    keys = [line.split("=", 1)[0].strip() for line in lines]
    assert keys == list(settings(RunConfig))
    assert (
        "  sac.hidden_sizes=A_LIST_OF_INT  (default [200, 200, 200])  hidden widths"
        in "\n".join(lines)
    )


def test_every_rule_is_declared_with_its_field():
    """One style: a rule is its field's metadata (or, for the agent's SACConfig, the ``sac``
    field's); the settings that must be checked have one."""
    ruled = {key for key, s in settings(RunConfig).items() if s.rule is not None}
    checked = {"seed", "threads", "compile", "schedule.total_steps", "sac.gamma", "sac.seed",
               "rewarder.batch_size", "prior.vae_scaler", "metric.velocities"}  # fmt: skip
    assert checked <= ruled
    assert not {key for key in ruled if key.partition(".")[0] in COMPONENTS}  # the components'
    with pytest.raises(ConfigError, match=r"^schedule\.eval_episodes = 0 is not allowed; expected"):
        RunConfig().with_overrides({"schedule.eval_episodes": 0})


def _spelled(value) -> str:
    """A value as ``--set`` spells it."""
    if value is None:
        return "none"
    if isinstance(value, bool):
        return str(value).lower()
    if isinstance(value, tuple):
        return ",".join(map(str, value))
    return str(value)


def test_set_takes_every_key():
    """``--set KEY=VALUE`` for every key in the settings list, each at its default."""
    default = RunConfig()
    for key, s in settings(RunConfig).items():
        assert default.with_overrides({key: _spelled(s.default)}) == default, key
