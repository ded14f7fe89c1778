"""Result files of runs with rigid vehicles: ``rigid_state``, ``torques``, ``rotation_drift``
and ``rotor_speeds`` are written with their units and read back unchanged; files that hold
only part of them, or hold them with the wrong shapes, are refused naming the field."""

from __future__ import annotations

import json
import zipfile
from pathlib import Path
from typing import Any

import numpy as np
import pytest

import tetherbar as tb
from tetherbar.config import load_scenario
from tetherbar.results import UNITS, ResultFileError, load_result, save_result

#: Long enough for a few dozen samples, short enough for the default suite.
DURATION = "duration=0.15"


@pytest.fixture(scope="module")
def runs() -> dict[str, tb.SimulationResult]:
    """The preset ``paper-circle-rigid`` for 0.15 s on its rotor plant and on the ideal rigid
    plant (one controller for both)."""
    rotors = load_scenario("paper-circle-rigid", [DURATION])
    ctrl = rotors.controller()
    ideal = load_scenario("paper-circle-rigid", [DURATION, "rotors.enabled=false"])
    return {
        "rotors": rotors.simulate(controller=ctrl),
        "ideal": ideal.simulate(controller=ctrl),
    }


def arrays(path: Path) -> dict[str, Any]:
    with np.load(path) as f:
        return {k: f[k] for k in f.files}


def meta(path: Path) -> dict[str, Any]:
    return json.loads(str(arrays(path)["meta"]))


def rewrite(path: Path, out: Path, *, drop: tuple[str, ...] = (), **change: Any) -> Path:
    """A copy of the result file ``path`` without the arrays ``drop`` and with ``change``."""
    values = {k: v for k, v in arrays(path).items() if k not in drop}
    values.update(change)
    np.savez_compressed(out, **values)
    return out


@pytest.mark.parametrize("plant", ["ideal", "rotors"])
def test_a_rigid_run_round_trips(runs: dict[str, tb.SimulationResult], plant: str,
                                 tmp_path: Path) -> None:  # fmt: skip
    res = runs[plant]
    assert res.status is tb.Status.SUCCESS and res.rigid_state is not None
    n = len(res.t)
    assert n > 10
    path = save_result(res, tmp_path / "result.npz")
    back = load_result(path)
    assert back.status is res.status and back.message == res.message
    assert back.stats == json.loads(json.dumps(res.stats))
    expected = {"rigid_state": (n, 48), "torques": (n, 2, 3), "rotation_drift": (n,)}
    if plant == "rotors":
        expected["rotor_speeds"] = (n, 2, 4)
    else:
        assert res.rotor_speeds is None and back.rotor_speeds is None
    for key, shape in expected.items():
        value = getattr(back, key)
        assert value.shape == shape, key
        np.testing.assert_array_equal(value, getattr(res, key), err_msg=key)  # lossless
    for key in ("state", "U", "omega_r", "tensions", "V", "W"):
        np.testing.assert_array_equal(getattr(back, key), getattr(res, key), err_msg=key)
    assert back.V.shape == (n, 5)  # V1..V5 of step 5
    # the units of every array written, the new ones included
    units = meta(path)["units"]
    assert set(units) == set(arrays(path)) - {"meta"}
    assert units["torques"] == UNITS["torques"] and "N m" in units["torques"]
    assert "rad/s" in units["rigid_state"] and units["rotation_drift"].startswith("1")
    assert ("rotor_speeds" in units) == (plant == "rotors")


def test_a_point_mass_file_has_no_rigid_arrays(tmp_path: Path) -> None:
    s = tb.paper.setup("paper", t_final=0.05)
    res = tb.simulate(s.params, tb.Controller(s.params, s.gains, s.reference, mode="paper"),
                      s.zbar0, s.t_final)  # fmt: skip
    path = save_result(res, tmp_path / "result.npz")
    assert not {"rigid_state", "torques", "rotation_drift", "rotor_speeds"} & set(arrays(path))
    back = load_result(path)
    assert back.rigid_state is None and back.torques is None and back.rotor_speeds is None


def test_a_file_without_units_still_loads(runs: dict[str, tb.SimulationResult],
                                          tmp_path: Path) -> None:  # fmt: skip
    """Files written before the units were recorded have no ``meta.units``."""
    path = save_result(runs["rotors"], tmp_path / "result.npz")
    m = meta(path)
    del m["units"]
    old = rewrite(path, tmp_path / "old.npz", meta=np.array(json.dumps(m)))
    back = load_result(old)
    np.testing.assert_array_equal(back.torques, runs["rotors"].torques)


def _meta_with(path: Path, **change: Any) -> np.ndarray:
    m = meta(path)
    m.update(change)
    return np.array(json.dumps(m))


#: Damaged rigid result files: (case, how to damage the file of the rotor run, the field the
#: message must name).
BAD_FILES: list[tuple[str, Any, str]] = [
    ("torques missing", lambda p, n: {"drop": ("torques",)}, "torques"),
    ("rigid_state missing", lambda p, n: {"drop": ("rigid_state",)}, "rigid_state"),
    ("rotation_drift missing", lambda p, n: {"drop": ("rotation_drift",)}, "rotation_drift"),
    ("rotor speeds without the rigid arrays",
     lambda p, n: {"drop": ("rigid_state", "torques", "rotation_drift")}, "rotor_speeds"),
    ("rigid_state with 47 columns", lambda p, n: {"rigid_state": np.zeros((n, 47))},
     "rigid_state"),
    ("torques as (N, 6)", lambda p, n: {"torques": np.zeros((n, 6))}, "torques"),
    ("rotor speeds as (N, 2, 3)", lambda p, n: {"rotor_speeds": np.zeros((n, 2, 3))},
     "rotor_speeds"),
    ("rotation drift with one sample too few", lambda p, n: {"rotation_drift": np.zeros(n - 1)},
     "rotation_drift"),
    ("torques of strings", lambda p, n: {"torques": np.full((n, 2, 3), "x")}, "torques"),
    ("rigid arrays with a 24-column state",
     lambda p, n: {"state": np.zeros((n, 24)), "V": np.zeros((n, 3)), "W": np.zeros((n, 3))},
     "rigid_state"),
    ("units not an object", lambda p, n: {"meta": _meta_with(p, units=["N m"])}, "meta.units"),
    ("a unit not a string", lambda p, n: {"meta": _meta_with(p, units={"torques": 1})},
     "meta.units"),
]  # fmt: skip


@pytest.mark.parametrize(("case", "damage", "key"), BAD_FILES, ids=[c[0] for c in BAD_FILES])
def test_a_damaged_rigid_file_is_refused_naming_the_field(
    runs: dict[str, tb.SimulationResult], tmp_path: Path, case: str, damage: Any, key: str,
    capsys: pytest.CaptureFixture[str],
) -> None:  # fmt: skip
    path = save_result(runs["rotors"], tmp_path / "result.npz")
    change = damage(path, len(runs["rotors"].t))
    bad = rewrite(path, tmp_path / "bad.npz", **change)
    with pytest.raises(ResultFileError) as info:
        load_result(bad)
    assert info.value.key == key, case
    assert str(bad) in str(info.value) and key in str(info.value)
    assert len(str(info.value)) < 400  # no echo of the arrays
    assert "Traceback" not in capsys.readouterr().err
    with zipfile.ZipFile(bad) as z:  # the damage is what the case says, not a broken archive
        assert "meta.npy" in z.namelist()
