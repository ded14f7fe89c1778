"""Every shipped preset gives the numbers pinned in ``tests/data/preset_numbers.json``.

The file was written by ``tests/data/make_preset_numbers.py`` before the redesign of the
package layout; the layout may change, the numbers may not. Regenerate it only for a
deliberate change of behaviour, and say so in the commit.

Tolerances follow from the solver settings, not from one machine's last bits:

- exact mode (DOP853 at ``rtol = atol = 1e-10``): tightening the tolerances to 1e-12 moves the
  pinned states by at most 5.4e-8 (point-to-point; 2e-11 on the circle), i.e. a global error of
  about ``540 rtol``. Two runs whose step sequences differ (another CPU's rounding) differ by at
  most the sum of their global errors, so states are held to ``2000 rtol``;
- paper mode (Euler, 10 ms, the authors' finite differences): the finite difference of a second
  difference amplifies rounding about 1e9 (``tests/test_paper_reproduction.py``), about 1e-7
  per step in ``omega_r``, which over 1300 steps of 10 ms moves the state by at most about
  1.3e-6: states are held to 2e-6.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from tetherbar.config import load_scenario, preset_names

PINNED = json.loads((Path(__file__).parent / "data" / "preset_numbers.json").read_text())
PRESETS: dict[str, Any] = PINNED["presets"]
#: Presets too long for the default suite (the rigid vehicles on the rotor plant: about 8 s
#: interpreted): their full run is marked slow, and their first seconds run by default.
SLOW = {"paper-circle-rigid"}
#: Simulated time of the short variant of a slow preset, s.
SHORT = 3.0


def tolerance(pinned: dict[str, Any]) -> float:
    return 2e-6 if pinned["mode"] == "paper" else 2000.0 * pinned["rtol"]


def test_every_shipped_preset_is_pinned() -> None:
    assert sorted(PRESETS) == sorted(preset_names())


@pytest.mark.parametrize(
    "name", [pytest.param(n, marks=pytest.mark.slow) if n in SLOW else n for n in sorted(PRESETS)]
)
def test_preset_gives_the_pinned_numbers(name: str) -> None:
    pinned = PRESETS[name]
    res = load_scenario(name).simulate()
    tol = tolerance(pinned)
    assert res.status.name == pinned["status"]
    if pinned["t_event_s"] is None:
        assert res.t_event is None
    else:
        assert res.t_event == pytest.approx(pinned["t_event_s"], abs=tol)
    assert res.t.size == pinned["n_samples"]
    index = np.searchsorted(res.t, np.array(pinned["t"]) - 1e-9)
    np.testing.assert_allclose(res.t[index], pinned["t"], rtol=0, atol=1e-12)
    np.testing.assert_allclose(res.state[index], pinned["state"], rtol=0, atol=tol)
    if "rigid_state" in pinned:
        np.testing.assert_allclose(res.rigid_state[index], pinned["rigid_state"], rtol=0, atol=tol)
    np.testing.assert_allclose(res.tensions[index], pinned["tensions"], rtol=tol, atol=tol)
    if pinned["U"] is not None:
        np.testing.assert_allclose(res.U[index], pinned["U"], rtol=tol, atol=tol)
    summary = res.summary()
    for key, value in pinned["summary"].items():
        assert summary[key] == pytest.approx(value, rel=tol, abs=tol), key


@pytest.mark.parametrize("name", sorted(SLOW))
def test_slow_preset_first_seconds_give_the_pinned_numbers(name: str) -> None:
    """The first :data:`SHORT` seconds of a slow preset: the same steps as the full run up to
    the last one (which the shorter run cuts at its end), so the same numbers to the same
    tolerance."""
    pinned = PRESETS[name]
    assert pinned["status"] == "SUCCESS"
    res = load_scenario(name, [f"duration={SHORT}"]).simulate()
    tol = tolerance(pinned)
    assert res.status.name == "SUCCESS" and res.t_event is None
    keep = [k for k, t in enumerate(pinned["t"]) if t <= SHORT + 1e-9]
    assert len(keep) == int(SHORT) + 1
    times = np.array(pinned["t"])[keep]
    index = np.searchsorted(res.t, times - 1e-9)
    np.testing.assert_allclose(res.t[index], times, rtol=0, atol=1e-12)
    for field in ("state", "rigid_state", "tensions", "U"):
        if pinned.get(field) is not None:
            want = np.array(pinned[field])[keep]
            np.testing.assert_allclose(getattr(res, field)[index], want, rtol=tol, atol=tol)
