"""Pose references: values, exact derivatives, rejection of unusable references."""

from __future__ import annotations

import math

import numpy as np
import pytest

import tetherbar as tb
from tetherbar.reference import REQUIRED_ORDER, ReferenceError_


def test_circle_is_the_papers():
    ref = tb.reference.Circle(radius=2.0, rate=tb.paper.AUTHORS_RATE, height=0.5)
    e = tb.paper.load_point_checks()["equilibrium_at_t0.1"]
    d = ref.evaluate(0.1, order=1)
    np.testing.assert_allclose(d["p"][0], e["p_star"], rtol=1e-14)
    np.testing.assert_allclose(d["p"][1], e["p_star_dot"], rtol=1e-13, atol=1e-15)
    np.testing.assert_allclose(d["n"][0], e["n_star"], rtol=1e-14)
    # n* = nrm(e3 x p*'), for both directions of travel
    for rate in (0.4, -0.4):
        d = tb.reference.Circle(rate=rate).evaluate(1.3, order=1)
        expected = np.cross([0, 0, 1], d["p"][1])
        np.testing.assert_allclose(d["n"][0], expected / np.linalg.norm(expected), atol=1e-15)


def test_exact_derivatives_match_finite_differences():
    ref = tb.reference.FigureEight(size=1.5, rate=0.5)
    t, h = 0.7, 1e-4
    d = ref.evaluate(t, order=REQUIRED_ORDER)
    for k in range(1, REQUIRED_ORDER + 1):
        lo = ref.evaluate(t - h, order=REQUIRED_ORDER)
        hi = ref.evaluate(t + h, order=REQUIRED_ORDER)
        for key in ("p", "n"):
            fd = (hi[key][k - 1] - lo[key][k - 1]) / (2 * h)
            np.testing.assert_allclose(d[key][k], fd, rtol=1e-5, atol=1e-6)


def test_figure_eight_bar_normal_to_path():
    ref = tb.reference.FigureEight()
    for t in np.linspace(0, 20, 17):
        d = ref.evaluate(float(t), order=1)
        assert abs(np.linalg.norm(d["n"][0]) - 1) < 1e-14
        assert abs(d["n"][0] @ d["p"][1]) < 1e-12 and d["n"][0][2] == 0.0


def test_point_to_point_is_smooth_and_rests_at_the_ends():
    ref = tb.reference.PointToPoint(
        start=(0, 0, 0), end=(1, 2, 0.5), t_start=1.0, duration=4.0,
        direction_start=(1, 0, 0), direction_end=(0, 1, 0),
    )  # fmt: skip
    for t in (1.0, 5.0):
        d = ref.evaluate(t, order=REQUIRED_ORDER)
        np.testing.assert_allclose(d["p"][1:], 0.0, atol=1e-12)
        np.testing.assert_allclose(d["n"][1:], 0.0, atol=1e-12)
    np.testing.assert_allclose(ref.evaluate(0.0)["p"][0], [0, 0, 0], atol=1e-15)
    np.testing.assert_allclose(ref.evaluate(6.0)["p"][0], [1, 2, 0.5], atol=1e-14)
    np.testing.assert_allclose(ref.evaluate(6.0)["n"][0], [0, 1, 0], atol=1e-14)
    mid = ref.evaluate(3.0)["n"][0]
    np.testing.assert_allclose(mid, [math.sqrt(0.5), math.sqrt(0.5), 0], atol=1e-14)


def test_hover_is_constant():
    d = tb.reference.Hover((1, 2, 3), (0, 2, 0)).evaluate(4.0, order=REQUIRED_ORDER)
    np.testing.assert_allclose(d["p"][0], [1, 2, 3])
    np.testing.assert_allclose(d["n"][0], [0, 1, 0])
    assert not d["p"][1:].any() and not d["n"][1:].any()


def test_rejections():
    with pytest.raises(ReferenceError_, match="n\\*\\(t\\) must be a unit vector"):
        tb.reference.PoseReference(lambda t: [t, 0, 0], lambda t: [1, 1, 0])
    with pytest.raises(ReferenceError_, match="math"):
        tb.reference.PoseReference(lambda t: [math.cos(t), 0, 0], lambda t: [1, 0, 0])
    with pytest.raises(ReferenceError_, match="3 components"):
        tb.reference.PoseReference(lambda t: [t, 0], lambda t: [1, 0, 0])
    with pytest.raises(ReferenceError_, match="order must be >= 5"):
        tb.reference.PointToPoint(order=3)
    with pytest.raises(ReferenceError_, match="not finite"):
        tb.reference.PoseReference(lambda t: [np.sqrt(t - 1.0), 0, 0], lambda t: [1, 0, 0])
    with pytest.raises(ReferenceError_, match="radius"):
        tb.reference.Circle(radius=-1.0)
    with pytest.raises(ReferenceError_, match="opposite"):
        tb.reference.PointToPoint(direction_start=(1, 0, 0), direction_end=(-1, 0, 0))


def test_non_finite_at_names_the_lowest_order():
    assert tb.reference.Circle().non_finite_at(100.0) is None
    # sqrt(t - 1): NaN before t = 1 s, finite at t = 1 s with an infinite first derivative
    ref = tb.reference.PoseReference(
        lambda t: [np.sqrt(t - 1.0), 0 * t, 0 * t], lambda t: [1 + 0 * t, 0 * t, 0 * t],
        check_times=[2.0],
    )  # fmt: skip
    assert ref.non_finite_at(2.0) is None
    assert ref.non_finite_at(0.5).startswith("p*(t) = [nan")
    assert ref.non_finite_at(1.0).startswith("p*'(t) = [inf")
