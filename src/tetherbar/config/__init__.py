"""Scenario files: the schema, TOML in and out, the presets, and the run record.

One module per concept:

- :mod:`.schema`: every key (dotted name, type, unit, bounds, meaning, why); the rows of
  ``[params]`` and ``[gains]`` come from the fields' metadata in :mod:`tetherbar.params`;
- :mod:`.toml`: the one reader (``tomllib``) and the one writer (``tomli-w``);
- :mod:`.check`: one value checked against its key, the file's keys, ``--set`` overrides;
- :mod:`.rules`: the checks that involve several keys (step 4, run size, initial pose,
  well-posedness);
- :mod:`.presets`: the scenario files shipped with the package;
- :mod:`.scenario`: the run record :class:`Scenario`, :func:`load_scenario`,
  :func:`parse_scenario`.

>>> from tetherbar.config import load_scenario
>>> load_scenario("hover-step").reference["kind"]
'hover'
"""

from __future__ import annotations

from .check import parse_override
from .presets import preset_descriptions, preset_names, preset_text
from .scenario import Scenario, Setup, load_scenario, parse_scenario
from .schema import (
    MAX_CONTROL_PERIODS,
    MAX_DURATION,
    MAX_FILE_BYTES,
    MAX_OVERRIDE_CHARS,
    MAX_SAMPLES,
    MAX_STEP4_GAIN,
    OPTIONAL_TABLES,
    SCHEMA,
    TABLES,
    Key,
    ScenarioError,
    markdown_table,
)
from .toml import value_text

__all__ = [
    "SCHEMA",
    "TABLES",
    "OPTIONAL_TABLES",
    "MAX_SAMPLES",
    "MAX_DURATION",
    "MAX_CONTROL_PERIODS",
    "MAX_STEP4_GAIN",
    "MAX_OVERRIDE_CHARS",
    "MAX_FILE_BYTES",
    "Key",
    "Scenario",
    "ScenarioError",
    "Setup",
    "load_scenario",
    "markdown_table",
    "parse_override",
    "parse_scenario",
    "preset_names",
    "preset_descriptions",
    "preset_text",
    "value_text",
]
