"""The presets: scenario files shipped with the package (``tetherbar/data/presets/*.toml``).

The paper's scenario is two of them: ``paper-fig4`` (the authors' run, paper mode) and
``paper-circle`` (the same task in exact mode); :func:`tetherbar.paper.setup` loads those.

>>> preset_names()[:2]
['figure-eight', 'hover-step']
"""

from __future__ import annotations

import difflib
import tomllib
from importlib import resources
from typing import Any

from ..state import show_path
from .schema import ScenarioError

__all__ = ["preset_names", "preset_text", "preset_descriptions", "not_found"]


def _preset_dir() -> Any:
    return resources.files("tetherbar").joinpath("data", "presets")


def preset_names() -> list[str]:
    """Names of the presets shipped with the package, sorted."""
    return sorted(
        p.name[: -len(".toml")] for p in _preset_dir().iterdir() if p.name.endswith(".toml")
    )


def preset_text(name: str) -> str:
    """The TOML text of a preset."""
    if name not in preset_names():
        raise ScenarioError(not_found(name))
    text: str = _preset_dir().joinpath(f"{name}.toml").read_text(encoding="utf-8")
    return text


def preset_descriptions() -> dict[str, str]:
    """Each preset's ``description`` key, by name."""
    return {
        name: str(tomllib.loads(preset_text(name)).get("description", ""))
        for name in preset_names()
    }


def not_found(what: str) -> str:
    """The message for a name that is neither a file nor a preset, with the closest preset."""
    names = preset_names()
    close = difflib.get_close_matches(what, names, n=1) if len(what) < 100 else []
    hint = f"; did you mean {close[0]}?" if close else ""
    return (
        f"{show_path(what)} is neither a scenario file nor a preset{hint} (presets: "
        f"{', '.join(names)}; tetherbar presets lists them)"
    )
