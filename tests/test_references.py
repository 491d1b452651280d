"""Tests of mrctrl.references: analytic derivatives against central differences, periodicity, start and end
conditions, the lateral full-pose manoeuvre, shapes and the registry."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from mrctrl.conventions import euler_rate_matrix, euler_to_quaternion
from mrctrl.errors import InputError
from mrctrl.references import (
    REFERENCES,
    Circle,
    FigureEight,
    Hover,
    Lateral,
    ReferencePoint,
    ReferenceSample,
    Step,
    get_reference,
)

CASES = [
    (Hover(position=(1.0, -2.0, 3.0), yaw=0.4), []),
    (Step(target=(1.0, 2.0, -0.5), time=1.5, start=(0.0, 0.5, 1.0)), [1.5]),
    (Circle(), [0.0, 2.0]),
    (Circle(radius=2.5, period=5.0, center=(3.0, -4.0, 2.0), ramp=0.0, yaw=-1.0), [0.0]),
    (Circle(radius=0.5, period=3.0, ramp=7.0), [0.0, 7.0]),
    (FigureEight(), [0.0, 2.0]),
    (FigureEight(size_x=4.0, size_y=3.0, period=6.0, center=(1.0, 1.0, 2.0), ramp=0.0), [0.0]),
    (Lateral(), [1.0, 4.0]),
    (Lateral(distance=-2.0, duration=1.5, start_time=0.0, axis="z", start=(1.0, 1.0, 1.0)), [0.0, 1.5]),
    (Lateral(distance=0.7, duration=2.0, start_time=-0.5, axis="X"), [-0.5, 1.5]),
]
IDS = [f"{ref.name}-{i}" for i, (ref, _) in enumerate(CASES)]


def _times_away_from(breaks: list[float], margin: float = 1e-3) -> np.ndarray:
    t = np.linspace(-2.0, 25.0, 4001)
    for b in breaks:
        t = t[np.abs(t - b) > margin]
    return t


def _central_difference(f, t: np.ndarray, h: float = 1e-5) -> np.ndarray:
    return (f(t + h) - f(t - h)) / (2 * h)


@pytest.mark.parametrize("ref, breaks", CASES, ids=IDS)
def test_analytic_derivatives_match_central_differences(ref, breaks):
    t = _times_away_from(breaks)
    s = ref.sample(t)
    np.testing.assert_allclose(s.velocity, _central_difference(lambda x: ref.sample(x).position, t),
                               rtol=0, atol=2e-8)
    np.testing.assert_allclose(s.acceleration, _central_difference(lambda x: ref.sample(x).velocity, t),
                               rtol=0, atol=2e-8)
    np.testing.assert_allclose(s.euler_rate, _central_difference(lambda x: ref.sample(x).euler, t),
                               rtol=0, atol=1e-12)
    assert np.max(np.abs(s.velocity)) > 0 or ref.name in ("hover", "step")


@pytest.mark.parametrize("ref, breaks", CASES, ids=IDS)
def test_level_attitude_constant_yaw_and_zero_rates(ref, breaks):
    s = ref.sample(np.linspace(-1.0, 20.0, 500))
    np.testing.assert_array_equal(s.euler[:, :2], 0.0)
    np.testing.assert_array_equal(s.euler[:, 2], ref.yaw)
    np.testing.assert_array_equal(s.euler_rate, 0.0)
    np.testing.assert_array_equal(s.body_rates, 0.0)


@pytest.mark.parametrize("ref", [CASES[2][0], CASES[4][0], CASES[5][0], CASES[7][0], CASES[8][0]],
                         ids=["circle", "circle-long-ramp", "figure8", "lateral", "lateral-z"])
def test_position_velocity_acceleration_are_continuous_at_the_breakpoints(ref):
    breaks = [0.0, getattr(ref, "ramp", 0.0)]
    if isinstance(ref, Lateral):
        breaks = [ref.start_time, ref.start_time + ref.duration]
    for b in breaks:
        before, after = ref.sample(np.array([b - 1e-9])), ref.sample(np.array([b + 1e-9]))
        for name in ("position", "velocity", "acceleration"):
            np.testing.assert_allclose(getattr(before, name), getattr(after, name), atol=1e-7, err_msg=name)


@pytest.mark.parametrize("ramp", [0.0, 2.0])
def test_circle_geometry_speed_and_periodicity(ramp):
    circle = Circle(radius=1.5, period=6.0, center=(3.0, 4.0, 1.0), ramp=ramp)
    t = np.linspace(ramp + 0.01, ramp + 12.0, 1200)  # ramp = 0: at rest up to t = 0 included
    s = circle.sample(t)
    offset = s.position - np.array([3.0, 4.0, 1.0])
    np.testing.assert_allclose(np.linalg.norm(offset[:, :2], axis=1), 1.5, atol=1e-12)
    np.testing.assert_allclose(offset[:, 2], 0.0, atol=1e-15)
    np.testing.assert_allclose(np.linalg.norm(s.velocity, axis=1), 2 * np.pi * 1.5 / 6.0, rtol=1e-12)
    np.testing.assert_allclose(np.linalg.norm(s.acceleration, axis=1), 1.5 * (2 * np.pi / 6.0) ** 2, rtol=1e-12)
    assert circle.speed == pytest.approx(2 * np.pi * 1.5 / 6.0)
    later = circle.sample(t + 6.0)
    np.testing.assert_allclose(later.position, s.position, atol=1e-12)
    np.testing.assert_allclose(later.velocity, s.velocity, atol=1e-12)
    # counter-clockwise about +Z_E
    assert np.all(np.cross(offset, s.velocity)[:, 2] > 0)
    # starts at the point nearest the origin of E: centre + r * (-3, -4) / 5, at rest when ramped
    start = circle.at(0.0)
    np.testing.assert_allclose(start.position, [3.0 - 0.9, 4.0 - 1.2, 1.0], atol=1e-12)
    np.testing.assert_allclose(circle.at(-3.0).position, start.position, atol=1e-12)
    if ramp > 0:
        np.testing.assert_array_equal(start.velocity, 0.0)
        np.testing.assert_array_equal(start.acceleration, 0.0)
    # after the ramp the phase lags the unramped one by half the ramp time
    t1 = ramp + 1.3
    angle = circle.start_angle + 2 * np.pi * (t1 - ramp / 2) / 6.0
    np.testing.assert_allclose(circle.at(t1).position, [3.0 + 1.5 * math.cos(angle), 4.0 + 1.5 * math.sin(angle), 1.0],
                               atol=1e-12)


def test_circle_about_the_origin_starts_on_plus_x():
    np.testing.assert_allclose(Circle(radius=2.0).at(0.0).position, [2.0, 0.0, 0.0], atol=1e-15)
    np.testing.assert_allclose(Circle(radius=2.0, center=(0.0, 0.0, 5.0)).at(0.0).position, [2.0, 0.0, 5.0])


@pytest.mark.parametrize("ramp", [0.0, 2.0])
def test_figure_eight_passes_origin_is_periodic_and_spans_its_size(ramp):
    fig = FigureEight(size_x=2.0, size_y=1.0, period=10.0, ramp=ramp)
    start = fig.at(0.0)
    np.testing.assert_array_equal(start.position, 0.0)
    if ramp > 0:
        np.testing.assert_array_equal(start.velocity, 0.0)
    t = np.linspace(ramp, ramp + 10.0, 20001)
    s = fig.sample(t)
    later = fig.sample(t + 10.0)
    np.testing.assert_allclose(later.position, s.position, atol=1e-12)
    np.testing.assert_allclose(later.acceleration, s.acceleration, atol=1e-12)
    assert np.max(np.abs(s.position[:, 0])) == pytest.approx(1.0, abs=1e-6)
    assert np.max(np.abs(s.position[:, 1])) == pytest.approx(0.5, abs=1e-6)
    np.testing.assert_array_equal(s.position[:, 2], 0.0)
    # the crossing point: the centre again half a period later (phase pi)
    np.testing.assert_allclose(fig.at(ramp / 2 + 5.0).position, 0.0, atol=1e-12)
    # implicit equation of the scaled Gerono lemniscate: (y / B)^2 = 4 (x / A)^2 (1 - (x / A)^2)
    x, y = s.position[:, 0] / 1.0, s.position[:, 1] / 0.5
    np.testing.assert_allclose(y**2, 4 * x**2 * (1 - x**2), atol=1e-12)


def test_lateral_starts_and_ends_at_rest_level_and_reaches_the_distance():
    lat = Lateral(distance=1.2, duration=3.0, start_time=1.0)
    before = lat.sample(np.linspace(-1.0, 1.0, 50))
    np.testing.assert_array_equal(before.position, 0.0)
    np.testing.assert_array_equal(before.velocity, 0.0)
    np.testing.assert_array_equal(before.acceleration, 0.0)
    after = lat.sample(np.linspace(4.0, 9.0, 50))
    np.testing.assert_allclose(after.position, np.tile([0.0, 1.2, 0.0], (50, 1)), atol=1e-15)
    np.testing.assert_array_equal(after.velocity, 0.0)
    np.testing.assert_array_equal(after.acceleration, 0.0)
    during = lat.sample(np.linspace(1.0, 4.0, 3001))
    np.testing.assert_array_equal(during.position[:, [0, 2]], 0.0)
    assert np.all(np.diff(during.position[:, 1]) >= 0)
    mid = lat.at(2.5)
    assert mid.position[1] == pytest.approx(0.6, abs=1e-15)
    assert mid.velocity[1] == pytest.approx(15 / 8 * 1.2 / 3.0, rel=1e-12)  # min-jerk peak speed
    assert np.max(during.velocity[:, 1]) == pytest.approx(15 / 8 * 1.2 / 3.0, rel=1e-9)
    # min-jerk peak acceleration 10 / sqrt(3) d / T^2 at tau = 1/2 -/+ sqrt(3)/6
    assert np.max(np.abs(during.acceleration[:, 1])) == pytest.approx(10 / math.sqrt(3) * 1.2 / 9.0, rel=1e-5)
    np.testing.assert_array_equal(during.euler, 0.0)
    np.testing.assert_array_equal(lat.initial_state(), [0, 0, 0, 1, 0, 0, 0, 0, 0, 0, 0, 0, 0])


def test_step_is_a_true_step():
    step = Step(target=(1.0, 0.0, 2.0), time=1.0, start=(0.0, 0.0, 1.0))
    s = step.sample(np.array([0.0, 0.999999, 1.0, 5.0]))
    np.testing.assert_array_equal(s.position, [[0, 0, 1], [0, 0, 1], [1, 0, 2], [1, 0, 2]])
    np.testing.assert_array_equal(s.velocity, 0.0)
    np.testing.assert_array_equal(s.acceleration, 0.0)


@settings(max_examples=40, deadline=None)
@given(
    radius=st.floats(0.1, 10.0), period=st.floats(1.0, 30.0), ramp=st.floats(0.1, 10.0),
    size_y=st.floats(0.1, 5.0), t=st.floats(-5.0, 60.0),
)
def test_derivatives_hold_for_random_parameters(radius, period, ramp, size_y, t):
    for ref in (Circle(radius=radius, period=period, ramp=ramp),
                FigureEight(size_x=radius, size_y=size_y, period=period, ramp=ramp),
                Lateral(distance=radius, duration=period, start_time=ramp)):
        breaks = [0.0, ramp] if not isinstance(ref, Lateral) else [ramp, ramp + period]
        if min(abs(t - b) for b in breaks) < 1e-3:
            continue
        ts = np.array([t])
        s = ref.sample(ts)
        scale = 1.0 + float(np.max(np.abs(s.position)))
        np.testing.assert_allclose(s.velocity, _central_difference(lambda x, r=ref: r.sample(x).position, ts),
                                   atol=1e-7 * scale)
        np.testing.assert_allclose(s.acceleration, _central_difference(lambda x, r=ref: r.sample(x).velocity, ts),
                                   atol=1e-7 * scale)


# ------------------------------------------------------------------------------------ samples and shapes
def test_sample_shapes_and_point_rule():
    fig = FigureEight()
    scalar = fig.sample(1.5)
    assert isinstance(scalar, ReferenceSample) and len(scalar) == 1
    assert scalar.position.shape == (1, 3) and scalar.t.shape == (1,)
    grid = fig.sample([0.0, 1.0, 2.0])
    assert grid.velocity.shape == (3, 3) and grid.euler_state().shape == (3, 12)
    assert grid.quaternion_state().shape == (3, 13)
    point = fig.at(1.5)
    assert isinstance(point, ReferencePoint) and point.t == 1.5
    assert point.position.shape == (3,) and point.euler_state().shape == (12,)
    np.testing.assert_array_equal(point.position, scalar.position[0])
    np.testing.assert_array_equal(grid.point(-1).position, grid.position[2])
    with pytest.raises(InputError, match="index"):
        grid.point(3)
    with pytest.raises(InputError, match="one time"):
        fig.at(np.array([1.0, 2.0]))
    with pytest.raises(InputError, match="1-D"):
        fig.sample(np.zeros((2, 2)))
    with pytest.raises(InputError, match="finite"):
        fig.sample([0.0, np.nan])
    with pytest.raises(ValueError):
        grid.position[0, 0] = 5.0  # read-only
    with pytest.raises(InputError, match="shape"):
        ReferenceSample(np.zeros(2), np.zeros((2, 3)), np.zeros((2, 3)), np.zeros((3, 3)), np.zeros((2, 3)),
                        np.zeros((2, 3)))


def test_states_and_body_rates_follow_the_conventions():
    hover = Hover(position=(1.0, 2.0, 3.0), yaw=0.7)
    x13 = hover.initial_state()
    np.testing.assert_allclose(x13[3:7], euler_to_quaternion([0.0, 0.0, 0.7]))
    np.testing.assert_array_equal(x13[:3], [1.0, 2.0, 3.0])
    np.testing.assert_array_equal(x13[7:], 0.0)
    np.testing.assert_array_equal(hover.at(0.0).euler_state(), [1, 2, 3, 0, 0, 0.7, 0, 0, 0, 0, 0, 0])
    # body rates of a general attitude: eta_dot = T(eta) omega  (conventions.euler_rate_matrix)
    rng = np.random.default_rng(0)
    euler = rng.uniform(-1.0, 1.0, (20, 3))
    euler_rate = rng.normal(size=(20, 3))
    s = ReferenceSample(np.arange(20.0), np.zeros((20, 3)), np.zeros((20, 3)), np.zeros((20, 3)), euler, euler_rate)
    for k in range(20):
        expected = np.linalg.solve(euler_rate_matrix(euler[k, 0], euler[k, 1]), euler_rate[k])
        np.testing.assert_allclose(s.body_rates[k], expected, atol=1e-12)


def test_references_are_frozen_and_suggest_a_duration():
    for name in REFERENCES:
        ref = get_reference(name)
        with pytest.raises(dataclasses.FrozenInstanceError):
            ref.yaw = 1.0
        assert ref.suggested_duration > 0 and ref.describe()


# ------------------------------------------------------------------------------------ registry and validation
def test_get_reference_names_and_alias():
    assert set(REFERENCES) == {"hover", "step", "circle", "figure8", "lateral", "takeoff", "land", "mission"}
    assert isinstance(get_reference("figure-eight"), FigureEight)
    assert get_reference(" Figure8 ", period=4.0) == FigureEight(period=4.0)
    assert get_reference("lateral", distance=2.0, axis="x") == Lateral(distance=2.0, axis="x")
    for name, cls in REFERENCES.items():
        ref = get_reference(name)
        assert isinstance(ref, cls) and ref.name == name


def test_get_reference_errors_list_the_valid_choices():
    with pytest.raises(InputError) as info:
        get_reference("spiral")
    message = str(info.value)
    assert "'spiral'" in message
    for name in ("hover", "step", "circle", "figure8", "figure-eight", "lateral"):
        assert name in message
    with pytest.raises(InputError, match=r"\['radiu'\].*radius, period, center, ramp, yaw"):
        get_reference("circle", radiu=2.0)


@pytest.mark.parametrize(
    "factory, fragment",
    [
        (lambda: Circle(radius=0.0), "Circle.radius"),
        (lambda: Circle(period=-1.0), "Circle.period"),
        (lambda: Circle(ramp=-0.1), "Circle.ramp"),
        (lambda: Circle(center=(0.0, 0.0)), "Circle.center"),
        (lambda: FigureEight(size_x=float("nan")), "FigureEight.size_x"),
        (lambda: FigureEight(period=0.0), "FigureEight.period"),
        (lambda: Lateral(axis="w"), "Lateral.axis"),
        (lambda: Lateral(duration=0.0), "Lateral.duration"),
        (lambda: Lateral(distance=float("inf")), "Lateral.distance"),
        (lambda: Hover(position=(0.0, float("nan"), 0.0)), "Hover.position"),
        (lambda: Hover(yaw="north"), "Hover.yaw"),
        (lambda: Step(time=float("nan")), "Step.time"),
    ],
)
def test_invalid_parameters_are_named(factory, fragment):
    with pytest.raises(InputError, match=fragment):
        factory()
