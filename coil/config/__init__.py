"""Typed run configuration: defaults from the paper's appendix, overridable from file or CLI.

:class:`RunConfig` (:mod:`~coil.config.schema`) is a frozen dataclass tree of every setting;
each component's own options are a declared section (:mod:`~coil.config.components`). A JSON,
TOML or YAML file (:mod:`~coil.config.files`) or ``--set section.key=value`` pairs
(:mod:`~coil.config.parse`) override the defaults; an unknown key fails with the list of valid
keys; each value is checked against the rule declared with its field
(:mod:`~coil.config.validate`); old files load onto today's sections
(:mod:`~coil.config.migrate`). A run's ``config.json`` holds its method's component sections
only. :mod:`~coil.config.presets` has named configs (``demo_config``).
"""

from coil.config.components import OPTIMIZER_SECTIONS, REWARDER_SECTIONS
from coil.config.device import check_device
from coil.config.files import MAX_CONFIG_BYTES, read_config_file
from coil.config.help import settings_help
from coil.config.parse import parse_set_arguments
from coil.config.schema import (
    MetricSettings,
    PriorSettings,
    ProbeSettings,
    RewarderSettings,
    RunConfig,
    ScheduleConfig,
    replay_size,
    run_threads,
)
from coil.config.validate import MAX_SEED

__all__ = [
    "MAX_CONFIG_BYTES",
    "MAX_SEED",
    "OPTIMIZER_SECTIONS",
    "REWARDER_SECTIONS",
    "MetricSettings",
    "PriorSettings",
    "ProbeSettings",
    "RewarderSettings",
    "RunConfig",
    "ScheduleConfig",
    "check_device",
    "parse_set_arguments",
    "read_config_file",
    "replay_size",
    "run_threads",
    "settings_help",
]
