"""Tests of mrctrl.wind: exact 1-cosine shape, Dryden parameters, exact discretisation (against a
Van Loan matrix exponential), realised intensity at two step sizes, spectrum, reproducibility,
composition and the wind-spec grammar."""

from __future__ import annotations

import math

import numpy as np
import pytest
import scipy.linalg
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.integrate import quad
from scipy.signal import welch

from mrctrl import wind as wind_module
from mrctrl.errors import InputError
from mrctrl.protocols import WindField
from mrctrl.wind import (
    CompositeWind,
    DrydenTurbulence,
    NoWind,
    OneMinusCosineGust,
    SteadyWind,
    dryden_low_altitude,
    parse_wind_spec,
)

FT = 0.3048
KT = 0.514444444444  # m/s


# ------------------------------------------------------------------------------------ 1-cosine gust
def test_one_minus_cosine_shape_is_exact():
    gust = OneMinusCosineGust(amplitude=3.0, duration=2.0, start=1.0)
    t = np.linspace(-1.0, 5.0, 6001)
    v = gust.velocity(t)
    # independent form of the same curve: A/2 (1 - cos 2x) = A sin^2 x
    inside = (t >= 1.0) & (t <= 3.0)
    expected = np.where(inside, 3.0 * np.sin(np.pi * (t - 1.0) / 2.0) ** 2, 0.0)
    np.testing.assert_allclose(v[:, 0], expected, rtol=0, atol=1e-12)
    np.testing.assert_array_equal(v[:, 1:], 0.0)
    assert gust.velocity(np.array([2.0]))[0, 0] == pytest.approx(3.0, abs=1e-15)  # peak at mid-gust
    assert np.all(v[~inside] == 0.0)
    assert gust.velocity(np.array([1.0 - 1e-9, 3.0 + 1e-9]))[:, 0].tolist() == [0.0, 0.0]
    integral, _ = quad(lambda s: gust.velocity(np.array([s]))[0, 0], 0.0, 4.0, points=[1.0, 3.0])
    assert integral == pytest.approx(3.0 * 2.0 / 2.0, rel=1e-10)


def test_one_minus_cosine_direction_is_normalised_and_sign_kept():
    gust = OneMinusCosineGust(amplitude=-2.0, duration=1.0, start=0.0, direction=(0.0, 3.0, 4.0))
    v = gust.velocity(np.array([0.5]))[0]
    np.testing.assert_allclose(v, [0.0, -2.0 * 0.6, -2.0 * 0.8], atol=1e-15)
    assert np.linalg.norm(v) == pytest.approx(2.0)


@pytest.mark.parametrize(
    "kwargs, fragment",
    [
        (dict(amplitude=float("nan"), duration=1.0), "amplitude"),
        (dict(amplitude=1.0, duration=0.0), "duration"),
        (dict(amplitude=1.0, duration=-1.0), "duration"),
        (dict(amplitude=1.0, duration=1.0, start=float("inf")), "start"),
        (dict(amplitude=1.0, duration=1.0, direction=(0.0, 0.0, 0.0)), "direction"),
        (dict(amplitude=1.0, duration=1.0, direction=(1.0, 0.0)), "direction"),
    ],
)
def test_one_minus_cosine_rejects_bad_parameters(kwargs, fragment):
    with pytest.raises(InputError, match=fragment):
        OneMinusCosineGust(**kwargs)


def test_steady_and_no_wind():
    t = np.linspace(0.0, 1.0, 7)
    np.testing.assert_array_equal(NoWind().velocity(t), np.zeros((7, 3)))
    np.testing.assert_array_equal(SteadyWind(velocity=(1.0, -2.0, 0.5)).velocity(t), np.tile([1.0, -2.0, 0.5], (7, 1)))
    assert SteadyWind((1, 2, 3)).velocity(0.3).shape == (1, 3)
    with pytest.raises(InputError, match="SteadyWind.velocity"):
        SteadyWind((1.0, float("nan"), 0.0))
    with pytest.raises(InputError, match="t must be"):
        NoWind().velocity(np.zeros((2, 2)))
    with pytest.raises(InputError, match="finite"):
        SteadyWind((1, 2, 3)).velocity(np.array([0.0, np.nan]))


def test_every_field_satisfies_the_protocol_and_describes_itself():
    fields = [NoWind(), SteadyWind((1, 0, 0)), OneMinusCosineGust(1, 1, 0), DrydenTurbulence("light"),
              OneMinusCosineGust(1, 1, 0) + DrydenTurbulence("light")]
    for f in fields:
        assert isinstance(f, WindField)
        text = f.describe()
        assert isinstance(text, str) and text
    assert "light" in fields[3].describe() and "1-cosine" in fields[4].describe()


# ------------------------------------------------------------------------------------ Dryden parameters
def _reference_parameters(w20_kt: float, h_m: float) -> tuple[np.ndarray, np.ndarray]:
    """MIL-F-8785C low altitude, computed in feet and knots, converted at the end."""
    h = h_m / FT
    sigma_w_kt = 0.1 * w20_kt
    sigma_u_kt = sigma_w_kt / (0.177 + 0.000823 * h) ** 0.4
    l_u_ft = h / (0.177 + 0.000823 * h) ** 1.2
    return (np.array([sigma_u_kt, sigma_u_kt, sigma_w_kt]) * KT, np.array([l_u_ft, l_u_ft, h]) * FT)


@pytest.mark.parametrize("severity, w20", [("light", 15.0), ("moderate", 30.0), ("severe", 45.0)])
@pytest.mark.parametrize("altitude", [2.0, 10.0, 100.0])
def test_dryden_low_altitude_parameters(severity, w20, altitude):
    sigma, lengths = dryden_low_altitude(severity, altitude)
    ref_sigma, ref_lengths = _reference_parameters(w20, altitude)
    np.testing.assert_allclose(sigma, ref_sigma, rtol=1e-9)
    np.testing.assert_allclose(lengths, ref_lengths, rtol=1e-12)
    turb = DrydenTurbulence(severity, altitude=altitude)
    np.testing.assert_allclose(turb.intensities, ref_sigma, rtol=1e-9)
    np.testing.assert_allclose(turb.scale_lengths, ref_lengths, rtol=1e-12)


def test_dryden_parameters_at_1000_ft_are_isotropic():
    # 0.177 + 0.000823 * 1000 = 1 exactly: sigma_u = sigma_w and every scale length equals h.
    sigma, lengths = dryden_low_altitude("moderate", 304.8)
    np.testing.assert_allclose(sigma, [3.0 * KT] * 3, rtol=1e-9)
    np.testing.assert_allclose(lengths, [304.8] * 3, rtol=1e-12)


def test_dryden_convection_speed_rule_and_axes():
    assert DrydenTurbulence("light").convection_speed == wind_module.NOMINAL_AIRSPEED
    assert DrydenTurbulence("light", airspeed=12.0).convection_speed == 12.0
    assert DrydenTurbulence("light", mean_wind=(0.0, 3.0, 0.0)).convection_speed == wind_module.NOMINAL_AIRSPEED
    turb = DrydenTurbulence("light", mean_wind=(0.0, 8.0, 1.0))
    assert turb.convection_speed == pytest.approx(math.hypot(8.0, 1.0))
    axes = turb.axes
    np.testing.assert_allclose(axes @ axes.T, np.eye(3), atol=1e-15)
    np.testing.assert_allclose(axes, [[0, 1, 0], [-1, 0, 0], [0, 0, 1]], atol=1e-15)
    np.testing.assert_allclose(DrydenTurbulence("light").axes, np.eye(3))
    np.testing.assert_allclose(turb.time_constants, turb.scale_lengths / turb.convection_speed)
    t = np.arange(0.0, 5.0, 0.01)
    np.testing.assert_allclose(turb.velocity(t), np.array([0.0, 8.0, 1.0]) + turb.components(t) @ axes, atol=1e-14)


@pytest.mark.parametrize(
    "kwargs, fragment",
    [
        (dict(severity="extreme"), "severity"),
        (dict(severity="light", sigma=(1, 1, 1)), "not both"),
        (dict(sigma=(1.0, -1.0, 1.0)), "sigma"),
        (dict(altitude=0.0), "altitude"),
        (dict(altitude=400.0), "altitude"),
        (dict(airspeed=0.0), "airspeed"),
        (dict(seed=-1), "seed"),
        (dict(seed=1.5), "seed"),
        (dict(mean_wind=(1.0, 2.0)), "mean_wind"),
    ],
)
def test_dryden_rejects_bad_parameters(kwargs, fragment):
    with pytest.raises(InputError, match=fragment):
        DrydenTurbulence(**kwargs)


def test_dryden_default_severity_and_explicit_sigma():
    assert DrydenTurbulence() == DrydenTurbulence("light")
    turb = DrydenTurbulence(sigma=(1.0, 2.0, 0.5), altitude=5.0)
    np.testing.assert_array_equal(turb.intensities, [1.0, 2.0, 0.5])
    assert turb.severity is None


# ------------------------------------------------------------------------------------ discretisation
def _van_loan(a: np.ndarray, b: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """Exact (Ad, Qd) of x' = A x + B n, n unit white noise, from one matrix exponential."""
    n = a.shape[0]
    m = np.zeros((2 * n, 2 * n))
    m[:n, :n] = -a
    m[:n, n:] = b @ b.T
    m[n:, n:] = a.T
    e = scipy.linalg.expm(m * dt)
    ad = e[n:, n:].T
    return ad, ad @ e[:n, n:]


@pytest.mark.parametrize("h", [1e-5, 1e-3, 0.05, 0.5, 3.0])
def test_second_order_discretisation_matches_van_loan(h):
    a = np.array([[-1.0, 0.0], [1.0, -1.0]])
    b = np.array([[1.0], [0.0]])
    ad_ref, qd_ref = _van_loan(a, b, h)
    decay, coupling, g11, g21, g22 = wind_module._second_order_step(np.array([h]))
    ad = decay[0] * np.array([[1.0, 0.0], [0.0, 1.0]]) + np.array([[0.0, 0.0], [coupling[0], 0.0]])
    np.testing.assert_allclose(ad, ad_ref, rtol=1e-12, atol=1e-14)
    np.testing.assert_allclose(ad, scipy.linalg.expm(a * h), rtol=1e-12, atol=1e-15)
    g = np.array([[g11[0], 0.0], [g21[0], g22[0]]])
    np.testing.assert_allclose(g @ g.T, qd_ref, rtol=1e-6, atol=1e-14 * min(h, 1.0))
    # the stationary covariance is preserved exactly by the discrete step: P = Ad P Ad^T + Qd
    p = scipy.linalg.solve_continuous_lyapunov(a, -b @ b.T)
    np.testing.assert_allclose(p, wind_module._P2, atol=1e-15)
    np.testing.assert_allclose(ad @ p @ ad.T + g @ g.T, p, atol=1e-14)
    assert wind_module._C2 @ p @ wind_module._C2 == pytest.approx(1.0, abs=1e-14)


def test_uniform_and_general_recursions_agree():
    rng = np.random.default_rng(5)
    e = rng.standard_normal((400, 3))
    h = np.full(399, 0.02)
    np.testing.assert_allclose(wind_module._first_order(h, e[:, 0], True),
                               wind_module._first_order(h, e[:, 0], False), atol=1e-12)
    np.testing.assert_allclose(wind_module._second_order(h, e[:, 1], e[:, 2], True),
                               wind_module._second_order(h, e[:, 1], e[:, 2], False), atol=1e-12)


# ------------------------------------------------------------------------------------ realised statistics
# Short correlation times (h = 1 m, V = 25 m/s: T_u = 0.31 s, T_w = 0.04 s) so that a long record holds
# thousands of correlation times. The sample std then has a relative error of about
# sqrt(T / 2D) < 0.9 % (u) for D = 2000 s; the 4 % bound is > 4 of those. At dt = 20 ms the w step is half
# its correlation time, where a forward-Euler shaping filter with noise scaled by 1/sqrt(dt) is off by
# tens of per cent.
FAST = dict(altitude=1.0, airspeed=25.0)


@pytest.mark.parametrize("dt, duration", [(1e-3, 2000.0), (2e-2, 20000.0)])
def test_dryden_realised_std_matches_intensity_at_any_step(dt, duration):
    turb = DrydenTurbulence("moderate", seed=11, **FAST)
    t = np.arange(0.0, duration, dt)
    comps = turb.components(t)
    np.testing.assert_allclose(comps.std(axis=0) / turb.intensities, 1.0, atol=0.04)
    assert np.all(np.abs(comps.mean(axis=0)) < 0.05 * turb.intensities)
    # velocity() of a field without mean wind is the same series along X, Y, Z of E
    np.testing.assert_array_equal(turb.velocity(t[:1000]), comps[:1000])


@pytest.mark.parametrize("dt", [1e-3, 2e-2])
def test_dryden_is_stationary_from_the_first_sample_with_default_parameters(dt):
    # Default h = 10 m, V = 5 m/s (T_u = 13.5 s): an ensemble over seeds checks the intensity at t = 0 and
    # after 20 steps without needing a record of many correlation times. 1500 seeds: ~1.8 % std error.
    turb = DrydenTurbulence("severe")
    t = np.arange(21) * dt
    samples = np.array([DrydenTurbulence("severe", seed=s).components(t)[[0, -1]] for s in range(1500)])
    for k in range(2):
        np.testing.assert_allclose(samples[:, k].std(axis=0) / turb.intensities, 1.0, atol=0.08)


def test_dryden_on_a_nonuniform_grid_keeps_the_intensity():
    turb = DrydenTurbulence("light", seed=2, **FAST)
    rng = np.random.default_rng(0)
    t = np.cumsum(rng.uniform(0.005, 0.015, size=100_000))
    np.testing.assert_allclose(turb.components(t).std(axis=0) / turb.intensities, 1.0, atol=0.05)


def _band_ratios(f, empirical, theoretical, edges):
    ratios = []
    for lo, hi in zip(edges[:-1], edges[1:], strict=True):
        band = (f >= lo) & (f < hi)
        assert band.sum() >= 1
        ratios.append(float(np.mean(empirical[band] / theoretical[band])))
    return np.array(ratios)


def test_dryden_spectrum_matches_the_dryden_form():
    """Welch PSD of u and w against the Dryden forms written here in Hz:
    S_u(f) = 2 pi Phi_u(2 pi f) = 4 sigma^2 T / (1 + (2 pi f T)^2),
    S_w(f) = 2 sigma^2 T (1 + 3 (2 pi f T)^2) / (1 + (2 pi f T)^2)^2, with T = L / V.
    Band means over 0.05..5 Hz (corner of u at 0.2 Hz, of w at 1.6 Hz, Nyquist 50 Hz); ~190 Welch
    averages give a few per cent scatter per band. A 2x error in L or V moves the high bands by 2x."""
    dt = 0.01
    turb = DrydenTurbulence("moderate", altitude=2.0, airspeed=20.0, seed=3)
    comps = turb.components(np.arange(0.0, 8000.0, dt))
    f, psd = welch(comps, fs=1.0 / dt, nperseg=4096, axis=0)
    tu, _, tw = turb.time_constants
    su, _, sw = turb.intensities
    s_u = 4 * su**2 * tu / (1 + (2 * np.pi * f * tu) ** 2)
    x = (2 * np.pi * f * tw) ** 2
    s_w = 2 * sw**2 * tw * (1 + 3 * x) / (1 + x) ** 2
    edges = np.geomspace(0.05, 5.0, 7)
    np.testing.assert_allclose(_band_ratios(f, psd[:, 0], s_u, edges), 1.0, atol=0.15)
    np.testing.assert_allclose(_band_ratios(f, psd[:, 2], s_w, edges), 1.0, atol=0.15)
    np.testing.assert_allclose(turb.psd(f)[:, 0], s_u, rtol=1e-12)
    np.testing.assert_allclose(turb.psd(f)[:, 2], s_w, rtol=1e-12)


def test_dryden_autocorrelation_of_u_is_exponential():
    dt = 0.02
    turb = DrydenTurbulence("light", seed=4, **FAST)
    u = turb.components(np.arange(0.0, 20000.0, dt))[:, 0]
    u = u - u.mean()
    tau_u = turb.time_constants[0]
    for lag in (5, 15, 30):  # 0.1, 0.3, 0.6 s
        rho = float(np.mean(u[:-lag] * u[lag:]) / np.mean(u * u))
        assert rho == pytest.approx(math.exp(-lag * dt / tau_u), abs=0.03)


def test_dryden_psd_integrates_to_the_variance():
    turb = DrydenTurbulence("severe", altitude=20.0, airspeed=8.0)
    for k in range(3):
        total, _ = quad(lambda f, k=k: turb.psd(np.array([f]))[0, k], 0.0, np.inf, limit=200)
        assert total == pytest.approx(turb.intensities[k] ** 2, rel=1e-6)


# ------------------------------------------------------------------------------------ reproducibility
def test_dryden_reproducible_from_seed():
    t = np.arange(0.0, 30.0, 1e-3)
    a = DrydenTurbulence("moderate", seed=7).velocity(t)
    np.testing.assert_array_equal(a, DrydenTurbulence("moderate", seed=7).velocity(t))
    b = DrydenTurbulence("moderate", seed=8).velocity(t)
    assert np.max(np.abs(a - b)) > 0.5
    coarse = np.arange(0.0, 30.0, 2e-2)
    c = DrydenTurbulence("moderate", seed=7).velocity(coarse)
    np.testing.assert_array_equal(c, DrydenTurbulence("moderate", seed=7).velocity(coarse))
    # a longer grid with the same first points reproduces them
    longer = np.arange(0.0, 60.0, 1e-3)
    np.testing.assert_array_equal(DrydenTurbulence("moderate", seed=7).velocity(longer)[: t.size], a)
    # the time origin does not matter (stationary process), the order of the request does not either
    np.testing.assert_allclose(DrydenTurbulence("moderate", seed=7).velocity(t + 100.0), a, rtol=0, atol=1e-12)
    perm = np.random.default_rng(1).permutation(t.size)
    np.testing.assert_array_equal(DrydenTurbulence("moderate", seed=7).velocity(t[perm]), a[perm])


# ------------------------------------------------------------------------------------ composition
def test_composition_adds_velocities_and_flattens():
    gust = OneMinusCosineGust(3.0, 2.0, 1.0, direction=(0.0, 1.0, 0.0))
    turb = DrydenTurbulence("light", seed=3)
    steady = SteadyWind((1.0, 0.0, 0.0))
    t = np.arange(0.0, 6.0, 1e-3)
    both = gust + turb
    assert isinstance(both, CompositeWind)
    np.testing.assert_allclose(both.velocity(t), gust.velocity(t) + turb.velocity(t), atol=1e-14)
    three = both + steady
    assert three.fields == (gust, turb, steady)
    assert (steady + both).fields == (steady, gust, turb)
    assert CompositeWind(gust, turb) == both
    assert sum([gust, turb, steady]) == three
    np.testing.assert_allclose(three.velocity(t), both.velocity(t) + [1.0, 0.0, 0.0], atol=1e-14)
    with pytest.raises(TypeError):
        gust + 1.0  # noqa: B018
    with pytest.raises(InputError, match="at least one"):
        CompositeWind()
    with pytest.raises(InputError, match="wind fields"):
        CompositeWind(gust, "dryden:light")


# ------------------------------------------------------------------------------------ wind-spec grammar
@pytest.mark.parametrize(
    "spec, expected",
    [
        ("none", NoWind()),
        ("steady:1,-2,0.5", SteadyWind((1.0, -2.0, 0.5))),
        ("1cos:3,2,1", OneMinusCosineGust(3.0, 2.0, 1.0)),
        ("1cos:3,2,1,0,1,0", OneMinusCosineGust(3.0, 2.0, 1.0, direction=(0.0, 1.0, 0.0))),
        ("dryden:light", DrydenTurbulence("light", seed=5)),
        ("dryden:Moderate", DrydenTurbulence("moderate", seed=5)),
        ("dryden:severe,20", DrydenTurbulence("severe", altitude=20.0, seed=5)),
        ("dryden:severe,20,12", DrydenTurbulence("severe", altitude=20.0, airspeed=12.0, seed=5)),
        ("1cos:3,2,1+dryden:light",
         CompositeWind(OneMinusCosineGust(3.0, 2.0, 1.0), DrydenTurbulence("light", seed=5))),
        (" steady:1e+0,0,0 + dryden:light + dryden:severe ",
         CompositeWind(SteadyWind((1.0, 0.0, 0.0)), DrydenTurbulence("light", seed=5),
                       DrydenTurbulence("severe", seed=6))),
    ],
)
def test_parse_wind_spec_forms(spec, expected):
    field = parse_wind_spec(spec, seed=5)
    assert field == expected
    again = parse_wind_spec(field.to_spec(), seed=5)
    assert again == field
    t = np.arange(0.0, 3.0, 0.01)
    np.testing.assert_array_equal(again.velocity(t), expected.velocity(t))


@settings(max_examples=60, deadline=None)
@given(
    values=st.lists(st.floats(-1e3, 1e3, allow_nan=False), min_size=3, max_size=3),
    duration=st.floats(1e-3, 1e3),
    direction=st.lists(st.floats(-10, 10), min_size=3, max_size=3).filter(lambda d: math.hypot(*d) > 1e-3),
)
def test_wind_spec_round_trips_exactly(values, duration, direction):
    steady = SteadyWind(values)
    gust = OneMinusCosineGust(values[0], duration, values[1], direction=direction)
    for f in (steady, gust, steady + gust):
        assert parse_wind_spec(f.to_spec()) == f


@pytest.mark.parametrize(
    "spec, fragment",
    [
        ("", "empty token"),
        ("gale:3", "unknown kind 'gale'"),
        ("steady:1,2", "expected 3"),
        ("steady:1,a,3", "'a' is not a number"),
        ("steady:1,2,inf", "not finite"),
        ("1cos:3,2", "expected 3 or 6"),
        ("1cos:3,0,1", "duration"),
        ("1cos:3,2,1,0,0,0", "direction"),
        ("dryden:extreme", "severity"),
        ("dryden:light,5000", "altitude"),
        ("dryden:light,10,0", "airspeed"),
        ("dryden:light,1,2,3", "expected 0 or 1 or 2"),
        ("none:1", "no arguments"),
        ("1cos:3,2,1+", "empty token"),
    ],
)
def test_parse_wind_spec_rejects_malformed(spec, fragment):
    with pytest.raises(InputError) as info:
        parse_wind_spec(spec)
    message = str(info.value)
    assert fragment in message
    assert "accepted forms" in message and "1cos:AMPLITUDE,DURATION,START[,DX,DY,DZ]" in message


def test_parse_wind_spec_names_the_bad_token():
    with pytest.raises(InputError, match=r"'dryden:extreme'"):
        parse_wind_spec("1cos:3,2,1+dryden:extreme")
    with pytest.raises(InputError, match="seed"):
        parse_wind_spec("dryden:light", seed=-3)
    with pytest.raises(InputError, match="string"):
        parse_wind_spec(None)  # type: ignore[arg-type]


def test_to_spec_refuses_fields_without_a_spec_form():
    with pytest.raises(InputError, match="no wind-spec form"):
        DrydenTurbulence(sigma=(1.0, 1.0, 1.0)).to_spec()
    with pytest.raises(InputError, match="no wind-spec form"):
        DrydenTurbulence("light", mean_wind=(1.0, 0.0, 0.0)).to_spec()
