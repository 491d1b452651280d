"""Benchmark: simulated seconds per wall second for the paper's Table 2 run (10 s at 1 kHz).

Compares, in the same run: the mrctrl fast path (compiled RK4 blocks through Function.buffer), a plain
numpy RK4 loop of the same physics (written independently here, also a cross-check of the result) and a
per-step Python call of the CasADi RK4 Function. Run by hand:  python bench/bench_simulation.py
"""

from __future__ import annotations

import statistics
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # run from a checkout without installing

from mrctrl import airframes  # noqa: E402
from mrctrl.conventions import GRAVITY, quaternion_to_rotation
from mrctrl.model import build_model
from mrctrl.scenarios import paper_table2_schedule, run_paper_table2


def numpy_rk4_table2(af) -> np.ndarray:
    E = af.movement_matrix()
    I = af.inertia_matrix
    Iinv = np.linalg.inv(I)
    D = np.array(af.body_drag)
    axes_spins = af.axes * af.spins
    sched = paper_table2_schedule()
    dt, steps = 1e-3, 10_000
    U = sched.omega_squared(np.arange(steps) * dt)

    def f(x, u):
        q, v, w = x[3:7], x[7:10], x[10:13]
        R = quaternion_to_rotation(q)
        wr = E @ u
        acc = R @ (wr[:3] - D * (R.T @ v)) / af.mass - np.array([0, 0, GRAVITY])
        om = np.sqrt(u + 1e-6) - 1e-3
        tau = wr[3:] + af.rotor_inertia * np.cross(w, axes_spins @ om) - np.cross(w, I @ w)
        qw, qx, qy, qz = q
        p, qq, r = w
        dq = 0.5 * np.array([-qx * p - qy * qq - qz * r, qw * p + qy * r - qz * qq, qw * qq + qz * p - qx * r,
                             qw * r + qx * qq - qy * p]) + (1 - q @ q) * q
        return np.concatenate([v, dq, acc, Iinv @ tau])

    x = np.zeros(13)
    x[3] = 1
    out = np.empty((steps + 1, 13))
    out[0] = x
    for k in range(steps):
        u = U[k]
        k1 = f(x, u)
        k2 = f(x + dt / 2 * k1, u)
        k3 = f(x + dt / 2 * k2, u)
        k4 = f(x + dt * k3, u)
        x = x + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        x[3:7] /= np.linalg.norm(x[3:7])
        out[k + 1] = x
    return out


def casadi_python_loop(af) -> np.ndarray:
    step = build_model(af).rk4_step(1e-3)
    U = paper_table2_schedule().omega_squared(np.arange(10_000) * 1e-3)
    x = np.zeros(13)
    x[3] = 1
    for k in range(10_000):
        x = np.array(step(x, U[k], 0, 0)).ravel()
    return x


def timed(fn, repeats):
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times), out


def main() -> None:
    af = airframes.default()
    run_paper_table2(af)  # build / load the compiled blocks once
    fast, res = timed(lambda: run_paper_table2(af), 20)
    npy, ref = timed(lambda: numpy_rk4_table2(af), 3)
    loop, _ = timed(lambda: casadi_python_loop(af), 3)
    err = np.abs(res.states - ref).max()
    print(f"Table 2 run, 10 s simulated at 1 kHz (median of repeats), max |state difference| fast vs numpy {err:.1e}")
    print(f"{'method':42s} {'wall [ms]':>10s} {'x real time':>12s} {'vs numpy':>9s}")
    for name, t in (("mrctrl fast path (compiled RK4 blocks)", fast), ("CasADi RK4 step called per step", loop),
                    ("plain numpy RK4 loop", npy)):
        print(f"{name:42s} {t * 1e3:10.2f} {10.0 / t:12.0f} {npy / t:8.1f}x")


if __name__ == "__main__":
    main()
