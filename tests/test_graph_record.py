"""GraphRecord, the base of the controllers' records of CasADi graphs: the fields in order,
and one FastFunction each, compiled to C only where asked."""

from __future__ import annotations

import shutil
from dataclasses import dataclass
from pathlib import Path

import casadi as ca
import numpy as np
import pytest

from tetherbar.control.graphs import GraphRecord


@dataclass(frozen=True)
class Pair(GraphRecord):
    square: ca.Function
    shift: ca.Function


def pair() -> Pair:
    x = ca.SX.sym("x", 2)
    return Pair(
        ca.Function("tb_rec_square", [x], [x**2]), ca.Function("tb_rec_shift", [x], [x + 1])
    )


def test_items_follow_the_fields() -> None:
    rec = pair()
    assert [name for name, _ in rec.items()] == ["square", "shift"]
    assert rec.items().__next__()[1] is rec.square


def test_fast_functions_interpreted_by_default() -> None:
    fast = pair().fast_functions()
    assert set(fast) == {"square", "shift"}
    assert fast["square"].function.class_name() == "SXFunction"
    np.testing.assert_allclose(fast["square"]([3.0, -2.0])[0], [9.0, 4.0])
    np.testing.assert_allclose(fast["shift"]([3.0, -2.0])[0], [4.0, -1.0])


@pytest.mark.skipif(
    shutil.which("gcc") is None and shutil.which("cc") is None, reason="needs a C compiler"
)
def test_fast_functions_compile_only_the_named(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setenv("TETHERBAR_CACHE", str(tmp_path))
    fast = pair().fast_functions(["shift"])
    assert fast["shift"].function.class_name() == "External"
    assert fast["square"].function.class_name() == "SXFunction"
    np.testing.assert_allclose(fast["shift"]([3.0, -2.0])[0], [4.0, -1.0])
