"""Force and torque ellipsoids (the paper's Figs. 7 and 8), with a stated definition.

Definition
    With the rotor box ``[lo, hi]`` (inputs omega^2), its centre ``u_c = (lo + hi) / 2`` and half-ranges
    ``D = diag((hi - lo) / 2)``, the force ellipsoid is the image of the unit ball of the normalised input
    ``v`` (``u = u_c + D v``, ``|v| <= 1``):

        { E_f u_c + E_f D v : |v| <= 1 }  =  { f : (f - c)^T (E_f D^2 E_f^T)^+ (f - c) <= 1 },

    with centre ``c = E_f u_c`` [N], shape matrix ``S = E_f D^2 E_f^T`` [N^2], semi-axes sqrt(eig S) along
    its eigenvectors. The unit ball lies inside the cube ``|v|_inf <= 1``, so the ellipsoid lies inside the
    exact attainable force set (the zonotope ``{E_f u : u in box}``), which is drawn beside it: the
    ellipsoid shows directions of authority, the zonotope the true limits. The torque ellipsoid is the same
    with E_tau [N m]. A rank-deficient map (flat multirotor: rank E_f = 1) gives a degenerate ellipsoid
    (a segment), with zero semi-axes.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from mrctrl.airframe import Airframe
from mrctrl.errors import InputError


@dataclass(frozen=True, eq=False)
class Ellipsoid:
    """``{centre + L v : |v| <= 1}`` in R^3 with ``L = G D`` (3 x n).

    Attributes
        centre: (3,); shape: (3, 3) shape matrix L L^T; semi_axes: (3,) descending; axes: (3, 3) the unit
        directions (columns) of the semi-axes; units: "N" or "N m".
    """

    centre: np.ndarray
    shape: np.ndarray
    semi_axes: np.ndarray
    axes: np.ndarray
    units: str

    @property
    def volume(self) -> float:
        """4/3 pi a b c [units^3]."""
        return float(4.0 / 3.0 * np.pi * np.prod(self.semi_axes))

    def surface(self, resolution: int = 24) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Mesh grids (X, Y, Z) of the surface, for ``plot_surface``."""
        if int(resolution) < 4:
            raise InputError(f"resolution must be >= 4, got {resolution!r}")
        u = np.linspace(0, 2 * np.pi, int(resolution))
        w = np.linspace(0, np.pi, int(resolution) // 2 + 1)
        sphere = np.stack([np.outer(np.cos(u), np.sin(w)), np.outer(np.sin(u), np.sin(w)),
                           np.outer(np.ones_like(u), np.cos(w))])  # (3, a, b)
        pts = np.einsum("ij,jab->iab", self.axes * self.semi_axes[None, :], sphere) + self.centre[:, None, None]
        return pts[0], pts[1], pts[2]

    def contains(self, points: np.ndarray, tol: float = 1e-9) -> np.ndarray:
        """Membership of the rows of ``points`` (k, 3) (for degenerate ellipsoids: within the flat hull)."""
        p = np.atleast_2d(np.asarray(points, dtype=float)) - self.centre
        y = p @ self.axes
        scale = max(float(self.semi_axes[0]), 1e-300)
        nz = self.semi_axes > 1e-12 * scale
        off = np.all(np.abs(y[:, ~nz]) <= tol * scale, axis=1) if (~nz).any() else np.ones(len(p), bool)
        return off & (np.sum((y[:, nz] / self.semi_axes[nz]) ** 2, axis=1) <= 1 + tol)


def ellipsoid_of_map(G: np.ndarray, lo: np.ndarray, hi: np.ndarray, units: str) -> Ellipsoid:
    """The ellipsoid of the map ``G`` (3, n) over the box [lo, hi] (see the module docstring)."""
    G = np.asarray(G, dtype=float)
    lo = np.asarray(lo, dtype=float)
    hi = np.asarray(hi, dtype=float)
    if G.ndim != 2 or G.shape[0] != 3 or lo.shape != (G.shape[1],) or hi.shape != (G.shape[1],):
        raise InputError(f"G must be 3 x n with n bounds, got G {G.shape}, lo {lo.shape}, hi {hi.shape}")
    L = G * ((hi - lo) / 2)[None, :]
    S = L @ L.T
    evals, evecs = np.linalg.eigh((S + S.T) / 2)
    order = np.argsort(evals)[::-1]
    semi = np.sqrt(np.maximum(evals[order], 0.0))
    return Ellipsoid(G @ ((lo + hi) / 2), S, semi, evecs[:, order], units)


def force_ellipsoid(airframe: Airframe) -> Ellipsoid:
    """Force ellipsoid [N] of ``airframe`` over its rotor limits."""
    lo, hi = airframe.rotor_limits()
    return ellipsoid_of_map(airframe.movement_matrix()[:3], lo, hi, "N")


def torque_ellipsoid(airframe: Airframe) -> Ellipsoid:
    """Torque ellipsoid [N m] of ``airframe`` over its rotor limits."""
    lo, hi = airframe.rotor_limits()
    return ellipsoid_of_map(airframe.movement_matrix()[3:], lo, hi, "N m")
