"""Figures of a tilt sweep (PNG, matplotlib's object API on the Agg canvas: no GUI, no global state).

============================ ========================================================================
file                         content
============================ ========================================================================
``force_maps.png``           Fig. 5 analogue: max force along +X, +Y, +Z against gamma, unconstrained
                             (solid) and at zero moment with the weight supported (dashed), per scheme
``torque_maps.png``          Fig. 6 analogue: max torque about X, Y, Z, unconstrained and decoupled
``lateral_authority.png``    the smallest zero-moment lateral force / weight against gamma (log scale)
``zero_moment_polytope.png`` volume of the zero-moment force polytope (and of the force zonotope)
                             against gamma, and its section at hover (Fz = m g) in the Fx-Fy plane
``force_ellipsoids_<s>.png`` Fig. 7 analogue: force ellipsoid inside the exact force zonotope, with the
                             zero-moment force polytope, per angle
``torque_ellipsoids.png``    Fig. 8 analogue: torque ellipsoid inside the exact torque zonotope
============================ ========================================================================
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure
from matplotlib.patches import Patch
from mpl_toolkits.mplot3d.art3d import Poly3DCollection

from mrctrl.airframe import Airframe
from mrctrl.capability import ConvexSet, capability

from .ellipsoids import Ellipsoid, force_ellipsoid, torque_ellipsoid
from .sweep import SweepResult

_COLORS = {"radial": "tab:blue", "radial-inward": "tab:blue", "radial-outward": "tab:green",
           "tangential": "tab:red"}
_DPI = 110


def _color(scheme: str, k: int) -> str:
    return _COLORS.get(scheme, f"C{k}")


def _save(fig: Figure, path: str | Path | None) -> Figure:
    if path is not None:
        fig.savefig(str(path), dpi=_DPI)
    return fig


def _scheme_label(result: SweepResult, scheme: str) -> str:
    if scheme == "radial":
        reports = result.by_scheme(scheme)
        if reports and reports[0].configuration:
            return f"radial ({reports[0].configuration})"
    return scheme


def _lateral_min(result: SweepResult, scheme: str, key: str) -> np.ndarray:
    """The smallest of a force map over +-X, +-Y, against the tilt (what the verdict uses)."""
    return np.min([result.series(scheme, f"{key}:{d}") for d in ("+x", "-x", "+y", "-y")], axis=0)


def plot_force_maps(result: SweepResult, path: str | Path | None = None) -> Figure:
    """Fig. 5 analogue (see the module docstring): the lateral panel shows the smallest force over +-X, +-Y --
    the number the actuation verdict uses (with its threshold) -- and the vertical panel +Z."""
    fig = Figure(figsize=(11, 4.4), layout="constrained")
    axes = fig.subplots(1, 2)
    tilts = np.asarray(result.tilts)
    for k, scheme in enumerate(result.schemes):
        c = _color(scheme, k)
        name = _scheme_label(result, scheme)
        axes[0].plot(tilts, _lateral_min(result, scheme, "max_force_unconstrained"), "-o", color=c, ms=4,
                     label=f"{name}: unconstrained")
        axes[0].plot(tilts, result.series(scheme, "lateral_force_at_hover"), "--s", color=c, ms=4, mfc="white",
                     label=f"{name}: zero moment, weight held")
        axes[1].plot(tilts, result.series(scheme, "max_force_unconstrained:+z"), "-o", color=c, ms=4,
                     label=f"{name}: unconstrained")
        axes[1].plot(tilts, result.series(scheme, "max_force_zero_moment:+z"), "--s", color=c, ms=4, mfc="white",
                     label=f"{name}: zero moment")
    first = result.reports[0]
    weight = first.weight
    axes[0].axhline(first.authority_threshold * weight, color="k", lw=0.8, ls="--",
                    label=f"verdict threshold {first.authority_threshold:.0%} of the weight")
    axes[0].set_ylabel("smallest max force over ±X_B, ±Y_B [N]")
    axes[0].set_title("Lateral force (the verdict's number)")
    axes[1].axhline(weight, color="k", lw=0.8, ls=":", label=f"weight m g = {weight:.1f} N")
    axes[1].set_ylabel("max force along +Z_B [N]")
    axes[1].set_title("Vertical force")
    for ax in axes:
        ax.set_xlabel("tilt angle γ [deg]")
        ax.grid(True, alpha=0.3)
    axes[0].legend(fontsize=7, loc="upper left")
    axes[1].legend(fontsize=7, loc="lower left")
    fig.suptitle(f"Maximum available force against tilt angle ({result.factory_name})")
    return _save(fig, path)


def plot_torque_maps(result: SweepResult, path: str | Path | None = None) -> Figure:
    """Fig. 6 analogue (see the module docstring)."""
    fig = Figure(figsize=(13, 4.2), layout="constrained")
    axes = fig.subplots(1, 3)
    tilts = np.asarray(result.tilts)
    for ax, label in zip(axes, ("+x", "+y", "+z"), strict=True):
        for k, scheme in enumerate(result.schemes):
            c = _color(scheme, k)
            name = _scheme_label(result, scheme)
            ax.plot(tilts, result.series(scheme, f"max_torque_unconstrained:{label}"), "-o", color=c, ms=4,
                    label=f"{name}: unconstrained")
            ax.plot(tilts, result.series(scheme, f"max_torque_decoupled:{label}"), "--s", color=c, ms=4,
                    mfc="white", label=f"{name}: hover force held")
        ax.set_xlabel("tilt angle γ [deg]")
        ax.set_ylabel(f"max torque about {label[1].upper()}_B [N m]")
        ax.set_title(f"Max torque about {label[1].upper()} ({label[0]})")
        ax.set_ylim(bottom=0)
        ax.grid(True, alpha=0.3)
    axes[0].legend(fontsize=7, loc="lower left")
    fig.suptitle(f"Maximum available torque against tilt angle ({result.factory_name})")
    fig.supxlabel(TORQUE_MAP_NOTE, fontsize=8)
    return _save(fig, path)


TORQUE_MAP_NOTE = (
    "unconstrained: any force may come with the torque.  hover force held: the force stays exactly (0, 0, m g), "
    "no lateral force at all.\nOn tilted rotors every thrust difference that makes a roll or pitch torque also "
    "pushes sideways, and only the small lateral authority of a small tilt can cancel it: the held value collapses "
    "at the first degrees\nof radial tilt and grows with the tilt. It is not lost roll authority: a vehicle that "
    "may tilt a little (the force along Z_B held, its sideways part free) keeps about the held value of γ = 0.")
"""The torque map's caption: why "hover force held" collapses at small tilts (issue 21)."""


def plot_lateral_authority(result: SweepResult, path: str | Path | None = None,
                           useful: float | None = None) -> Figure:
    """Lateral authority (smallest of the +-X/+-Y zero-moment forces / weight) against gamma, log scale, with
    the verdict's threshold (``useful``, default the reports' own)."""
    useful = result.reports[0].authority_threshold if useful is None else useful
    fig = Figure(figsize=(7, 4.5), layout="constrained")
    ax = fig.subplots()
    tilts = np.asarray(result.tilts)
    floor = 1e-5
    for k, scheme in enumerate(result.schemes):
        la = result.series(scheme, "lateral_authority") * 100
        ax.semilogy(tilts, np.maximum(la, floor * 100), "-o", color=_color(scheme, k),
                    label=_scheme_label(result, scheme))
    ax.axhline(useful * 100, color="k", ls="--", lw=0.8, label=f"{useful:.0%} of weight")
    ax.set_xlabel("tilt angle γ [deg]")
    ax.set_ylabel("lateral force at zero moment [% of weight]")
    ax.set_title("Lateral authority at hover (0 plotted at the floor)")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend()
    return _save(fig, path)


def plot_zero_moment_polytope(result: SweepResult, path: str | Path | None = None,
                              section_tilts: Sequence[float] | None = None) -> Figure:
    """Zero-moment force polytope volume against gamma (with two or more angles) and its hover section (Fx, Fy at
    Fz = m g) per scheme: the forces available at zero moment, the most useful picture of one design."""
    n_s = len(result.schemes)
    against_tilt = len(result.tilts) >= 2
    fig = Figure(figsize=(max((5 if against_tilt else 0) + 4.6 * n_s, 7.0), 4.8), layout="constrained")
    axes = np.atleast_1d(fig.subplots(1, n_s + (1 if against_tilt else 0)))
    tilts = np.asarray(result.tilts)
    ax = axes[0]
    for k, scheme in enumerate(result.schemes if against_tilt else ()):
        c = _color(scheme, k)
        name = _scheme_label(result, scheme)
        vz = result.series(scheme, "zero_moment_force_polytope_volume")
        ax.semilogy(tilts, np.where(vz > 0, vz, np.nan), "-o", color=c, label=f"{name}: zero-moment polytope")
        vzon = result.series(scheme, "force_zonotope_volume")
        ax.semilogy(tilts, np.where(vzon > 0, vzon, np.nan), ":", color=c, label=f"{name}: force zonotope")
    if against_tilt:
        ax.set_xlabel("tilt angle γ [deg]")
        ax.set_ylabel("volume [N³] (0 not shown)")
        ax.set_title("Attainable force set volume")
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=7)
    default_picks = [t for t in result.tilts if t > 0][::3] if against_tilt else list(result.tilts)
    picks = list(section_tilts) if section_tilts is not None else default_picks
    picks = [t for t in picks if t in result.tilts]
    cmap = [f"C{i}" for i in range(10)]
    for ax, scheme in zip(axes[1:] if against_tilt else axes, result.schemes, strict=True):
        reports = result.by_scheme(scheme)
        for j, t in enumerate(picks):
            r = reports[result.tilts.index(t)]
            if r.airframe is None:
                continue
            section = capability(r.airframe).wrench_set.hover_lateral_section()
            if section.dimension == 2:
                v = _polygon_order(section.vertices)
                ax.fill(v[:, 0], v[:, 1], alpha=0.25, color=cmap[j % 10])
                ax.plot(np.append(v[:, 0], v[0, 0]), np.append(v[:, 1], v[0, 1]), color=cmap[j % 10],
                        label=f"γ = {t:g}°")
            else:
                ax.plot(section.vertices[:, 0], section.vertices[:, 1], "o-", color=cmap[j % 10],
                        label=f"γ = {t:g}° (degenerate)")
        ax.set_xlabel("F_x [N]")
        ax.set_ylabel("F_y [N]")
        ax.set_title(f"{_scheme_label(result, scheme)}: lateral force at hover\n(zero moment, F_z = m g)")
        ax.set_aspect("equal", adjustable="datalim")
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=7)
    fig.suptitle("Zero-moment force polytope")
    return _save(fig, path)


def _polygon_order(v: np.ndarray) -> np.ndarray:
    c = v.mean(axis=0)
    return v[np.argsort(np.arctan2(v[:, 1] - c[1], v[:, 0] - c[0]))]


def _draw_set(ax: object, ell: Ellipsoid, region: ConvexSet, color_set: str, color_ell: str) -> None:
    """Ellipsoid surface plus the exact attainable set (translucent faces, or a segment if flat)."""
    X, Y, Z = ell.surface(28)
    ax.plot_surface(X, Y, Z, color=color_ell, alpha=0.5, linewidth=0, shade=False)
    _draw_hull(ax, region, color_set, 0.12, lw=0.3)


def _draw_hull(ax: object, region: ConvexSet, color: str, alpha: float, lw: float = 0.5) -> None:
    """Faces of a 3-D convex set, or its extent along Z as a segment when it is flat."""
    faces = region.triangles()
    if faces:
        ax.add_collection3d(Poly3DCollection(faces, facecolor=color, edgecolor=color, alpha=alpha, linewidths=lw))
    elif region.vertices.shape[0] >= 2:
        v = region.vertices
        ax.plot(*v[[int(np.argmin(v[:, 2])), int(np.argmax(v[:, 2]))]].T, color=color, lw=2.5)


def plot_force_ellipsoids(airframes: Sequence[Airframe], path: str | Path | None = None,
                          title: str = "Force ellipsoids") -> Figure:
    """Fig. 7 analogue: one 3-D panel per airframe (e.g. the Table 1 angles), ellipsoid (blue) inside the
    exact force zonotope (orange), and the zero-moment force polytope (dark red). Common axis limits across
    panels, so that the growth of the lateral force with the tilt is visible; the Fx/Fy axes are not at the
    scale of Fz."""
    afs = list(airframes)
    ncol = min(5, max(1, len(afs)))
    nrow = int(np.ceil(len(afs) / ncol))
    fig = Figure(figsize=(max(3.3 * ncol, 7.0), 3.4 * nrow + 1.0), layout="constrained")
    sets = [(force_ellipsoid(af), capability(af).wrench_set.force_zonotope()) for af in afs]
    lat = max(float(np.max(np.abs(z.vertices[:, :2]))) for _, z in sets) or 1.0
    zmax = max(float(np.max(z.vertices[:, 2])) for _, z in sets)
    for k, (af, (ell, zono)) in enumerate(zip(afs, sets, strict=True)):
        ax = fig.add_subplot(nrow, ncol, k + 1, projection="3d")
        _draw_set(ax, ell, zono, "tab:orange", "tab:blue")
        _draw_hull(ax, capability(af).zero_moment_force_polytope, "darkred", 0.2)
        ax.set_xlim(-lat, lat)
        ax.set_ylim(-lat, lat)
        ax.set_zlim(0, zmax)
        _label_3d(ax, ("$F_x$ [N]", "$F_y$ [N]", "$F_z$ [N]"))
        ax.set_title(f"γ = {af.tilt_deg:g}°  ({_short_name(af)})", fontsize=9)
    fig.legend(handles=[Patch(facecolor="tab:blue", alpha=0.5, label="force ellipsoid"),
                        Patch(facecolor="tab:orange", edgecolor="tab:orange", alpha=0.35,
                              label="exact force zonotope (every rotor command in its limits)"),
                        Patch(facecolor="darkred", edgecolor="darkred", alpha=0.5,
                              label="forces attainable at zero moment")],
               loc="outside lower center", ncol=3, fontsize=8, frameon=False)
    fig.suptitle(f"{title}: the ellipsoid inside the exact sets")
    return _save(fig, path)


def _label_3d(ax: object, labels: tuple[str, str, str]) -> None:
    """Axis labels of a 3-D panel, small, with room for the z label inside the panel (a 3-D axes draws it
    outside its box otherwise)."""
    for setter, text in zip((ax.set_xlabel, ax.set_ylabel, ax.set_zlabel), labels, strict=True):
        setter(text, fontsize=7, labelpad=1)
    ax.tick_params(labelsize=6, pad=0)
    ax.set_box_aspect(None, zoom=0.72)


def plot_torque_ellipsoids(airframes: Sequence[Airframe], path: str | Path | None = None,
                           title: str = "Torque ellipsoids") -> Figure:
    """Fig. 8 analogue: torque ellipsoid (green) inside the exact torque zonotope (purple), equal axes."""
    afs = list(airframes)
    ncol = min(4, max(1, len(afs)))
    nrow = int(np.ceil(len(afs) / ncol))
    fig = Figure(figsize=(max(3.6 * ncol, 7.0), 3.7 * nrow + 1.0), layout="constrained")
    sets = [(torque_ellipsoid(af), capability(af).wrench_set.torque_zonotope()) for af in afs]
    lim = max(float(np.max(np.abs(z.vertices))) for _, z in sets) or 1.0
    for k, (af, (ell, zono)) in enumerate(zip(afs, sets, strict=True)):
        ax = fig.add_subplot(nrow, ncol, k + 1, projection="3d")
        _draw_set(ax, ell, zono, "tab:purple", "tab:green")
        for setter in (ax.set_xlim, ax.set_ylim, ax.set_zlim):
            setter(-lim, lim)
        _label_3d(ax, (r"$\tau_x$ [N m]", r"$\tau_y$ [N m]", r"$\tau_z$ [N m]"))
        ax.set_title(f"γ = {af.tilt_deg:g}°  ({_short_name(af)})", fontsize=9)
    fig.legend(handles=[Patch(facecolor="tab:green", alpha=0.5, label="torque ellipsoid"),
                        Patch(facecolor="tab:purple", edgecolor="tab:purple", alpha=0.35,
                              label="exact torque zonotope (every rotor command in its limits)")],
               loc="outside lower center", ncol=2, fontsize=8, frameon=False)
    fig.suptitle(f"{title}: the ellipsoid inside the exact set")
    return _save(fig, path)


def _short_name(af: Airframe) -> str:
    lay = af.layout
    if lay is None:
        return af.name
    return f"{lay.scheme}{'-' + lay.configuration if lay.scheme == 'radial' else ''}"


def save_sweep_figures(result: SweepResult, out_dir: str | Path) -> dict[str, Path]:
    """Write every figure of the module docstring into ``out_dir``; returns {figure name: path}.

    With a single tilt angle only the ellipsoid figures are drawn."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    paths: dict[str, Path] = {}

    def keep(name: str, fig_fn: object, *args: object) -> None:
        p = out / f"{name}.png"
        fig_fn(*args, p)  # type: ignore[operator]
        paths[name] = p

    if len(result.tilts) >= 2:  # curves against the tilt need at least two angles
        keep("force_maps", plot_force_maps, result)
        keep("torque_maps", plot_torque_maps, result)
        keep("lateral_authority", plot_lateral_authority, result)
    keep("zero_moment_polytope", plot_zero_moment_polytope, result)
    for scheme in result.schemes:
        afs = [r.airframe for r in result.by_scheme(scheme) if r.airframe is not None]
        if afs:
            keep(f"force_ellipsoids_{scheme}", plot_force_ellipsoids, afs)
    picks = []
    for scheme in result.schemes:
        reports = result.by_scheme(scheme)
        chosen = {reports[0].tilt_deg, reports[-1].tilt_deg}
        picks += [r.airframe for r in reports if r.tilt_deg in chosen and r.airframe is not None]
    if picks:
        keep("torque_ellipsoids", plot_torque_ellipsoids, picks)
    return paths
