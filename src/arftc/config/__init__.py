"""Configuration files: one pydantic model per concept, built from the domain classes.

The campaign file's models are in :mod:`arftc.campaign.file` (built on these).

* :mod:`.scenario` -- the scenario file (models, dict <-> :class:`~arftc.Scenario`, JSON Schema);
* :mod:`.files` -- reading TOML, the one ``--set KEY=VALUE`` grammar, writing TOML;
* :mod:`.errors` -- :class:`ScenarioError` and the ``FILE: key.path: reason`` lines.
"""

from .errors import ScenarioError, split_key_path
from .files import (
    apply_overrides,
    load_scenario,
    parse_sets,
    read_scenario_dict,
    read_toml,
    scenario_toml,
)
from .scenario import (
    scenario_from_config,
    scenario_from_dict,
    scenario_schema,
    scenario_to_dict,
)

__all__ = [
    "ScenarioError",
    "apply_overrides",
    "load_scenario",
    "parse_sets",
    "read_scenario_dict",
    "read_toml",
    "scenario_from_config",
    "scenario_from_dict",
    "scenario_schema",
    "scenario_to_dict",
    "scenario_toml",
    "split_key_path",
]
