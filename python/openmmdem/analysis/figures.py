"""Pictures of the analysis results (PNG), matplotlib's object API with the Agg canvas (no
pyplot state, no display needed).  Each function takes result objects and a path, writes
one PNG and returns the path."""
from __future__ import annotations

import math

import numpy as np
from matplotlib.collections import LineCollection, PolyCollection
from matplotlib.figure import Figure

from .nearwall import PAPER_NEAR_WALL_MEASURED, PAPER_NEAR_WALL_SIMULATED

__all__ = ["plot_horizontal_sections", "plot_vertical_sections", "plot_packing_horizontal",
           "plot_packing_vertical", "plot_tangential_profile", "plot_near_wall", "plot_snapshots",
           "draw_snapshot", "plot_mixing", "plot_impeller_torque"]

MM = 1e3


def _save(fig, path, dpi=110):
    fig.savefig(path, dpi=dpi)
    return path


def _grid_axes(n, ncols=4, size=3.0, aspect_equal=True):
    nrows = int(math.ceil(n / ncols))
    fig = Figure(figsize=(size * ncols + 1.0, size * nrows + 0.4))
    fig.subplots_adjust(left=0.05, right=0.86, bottom=0.06, top=0.9, wspace=0.35, hspace=0.45)
    axes = fig.subplots(nrows, ncols, squeeze=False).ravel()
    for ax in axes[n:]:
        ax.set_visible(False)
    if aspect_equal:
        for ax in axes[:n]:
            ax.set_aspect("equal")
    return fig, axes[:n]


def _impeller_xz(ax, impeller, y, color="0.35", lw=1.0, zorder=0):
    """Outline of the impeller's cross-section at height ``y`` (m) in the x-z plane.
    impeller: (vertices, triangles) in the blade frame."""
    if impeller is None:
        return
    from trimesh.intersections import mesh_plane
    import trimesh
    seg = mesh_plane(trimesh.Trimesh(*impeller, process=False), [0.0, 1.0, 0.0], [0.0, y, 0.0])
    if len(seg):
        ax.add_collection(LineCollection(seg[:, :, [0, 2]] * MM, colors=color, linewidths=lw, zorder=zorder))


def _bowl_circle(ax, radius):
    a = np.linspace(0, 2 * math.pi, 200)
    ax.plot(radius * MM * np.cos(a), radius * MM * np.sin(a), "k-", lw=0.8)


def plot_horizontal_sections(avg, path, impeller=None, bowl_radius=0.036, sense=1.0):
    """Fig. 9: blade-relative (v_x, v_z) vectors in every horizontal slab, coloured by speed.

    Parameters
    ----------
    avg : SectionAverages
        The horizontal sections (:class:`~openmmdem.analysis.sections.SectionAccumulator` on a
        :class:`~openmmdem.analysis.grids.HorizontalGrid`), velocities in m/s.
    path : str or Path
        The PNG file to write.
    impeller : (vertices, triangles), optional
        The impeller in the blade frame (vertices in m); its section at mid-slab is outlined.
    bowl_radius : float, optional
        The bowl's radius (m): the circle drawn and the extent of the axes.
    sense : float, optional
        The impeller's :attr:`~openmmdem.analysis.ImpellerMotion.sense` (+1 or -1, for the title).

    Returns
    -------
    str or Path
        ``path``, the PNG written.
    """
    g = avg.grid
    fig, axes = _grid_axes(g.n_slabs)
    X, Z = np.meshgrid(g.x_centres * MM, g.z_centres * MM, indexing="ij")
    # A floor on the arrow scale, so a field at rest does not blow round-off up to arrows.
    vmax = max(np.nanmax(avg.speed()) if np.isfinite(avg.speed()).any() else 0.0, 1e-3)
    for s, ax in enumerate(axes):
        y0, y1 = g.y_edges[s], g.y_edges[s + 1]
        _impeller_xz(ax, impeller, 0.5 * (y0 + y1))
        _bowl_circle(ax, bowl_radius)
        u, w = avg.mean["v_x"][s], avg.mean["v_z"][s]
        ok = np.isfinite(u)
        q = ax.quiver(X[ok], Z[ok], u[ok], w[ok], np.hypot(u[ok], w[ok]), cmap="viridis",
                      clim=(0, vmax), angles="xy", scale_units="xy", scale=vmax / (g.cell_size * MM))
        ax.set_title(f"{y0 * MM:.1f}-{y1 * MM:.1f} mm", fontsize=9)
        ax.set_xlim(-bowl_radius * MM * 1.05, bowl_radius * MM * 1.05)
        ax.set_ylim(-bowl_radius * MM * 1.05, bowl_radius * MM * 1.05)
        ax.set_xlabel("x (mm)", fontsize=8)
        ax.set_ylabel("z (mm)", fontsize=8)
    fig.colorbar(q, cax=fig.add_axes([0.89, 0.15, 0.015, 0.7]), label="blade-relative speed (m/s)")
    turning = "+x to +z" if sense > 0 else "+z to +x"
    fig.suptitle(f"Blade-relative velocity, horizontal sections (impeller turns {turning})")
    return _save(fig, path)


def plot_vertical_sections(avg, path):
    """Fig. 10: (v_r, v_y) vectors in every folded wedge, coloured by their magnitude.

    Parameters
    ----------
    avg : SectionAverages
        The vertical sections (on a :class:`~openmmdem.analysis.grids.VerticalGrid`), m/s.
    path : str or Path
        The PNG file to write.

    Returns
    -------
    str or Path
        ``path``, the PNG written.
    """
    g = avg.grid
    fig, axes = _grid_axes(g.n_wedges, size=2.8, aspect_equal=True)
    R, Yc = np.meshgrid(g.r_centres * MM, g.y_centres * MM, indexing="ij")
    mag = np.hypot(avg.mean["v_r"], avg.mean["v_y"])
    vmax = max(np.nanmax(mag) if np.isfinite(mag).any() else 0.0, 1e-3)
    e = g.wedge_edges_deg
    for k, ax in enumerate(axes):
        u, w = avg.mean["v_r"][k], avg.mean["v_y"][k]
        ok = np.isfinite(u)
        q = ax.quiver(R[ok], Yc[ok], u[ok], w[ok], mag[k][ok], cmap="viridis", clim=(0, vmax),
                      angles="xy", scale_units="xy", scale=vmax / (g.radial_size * MM))
        ax.set_title(f"{e[k]:.0f}-{e[k + 1]:.0f} deg behind blade", fontsize=8)
        ax.set_xlim(0, g.radius * MM)
        ax.set_ylim(0, g.y_edges[-1] * MM)
        ax.set_xlabel("r (mm)", fontsize=8)
        ax.set_ylabel("y (mm)", fontsize=8)
    fig.colorbar(q, cax=fig.add_axes([0.89, 0.15, 0.015, 0.7]), label="|(v_r, v_y)| (m/s)")
    fig.suptitle("Radial and vertical velocity, vertical sections (symmetric copies pooled)")
    return _save(fig, path)


def plot_packing_horizontal(pd, grid, path, impeller=None, bowl_radius=0.036):
    """Fig. 12: Eq. 18 packing density in every horizontal slab.

    Parameters
    ----------
    pd : PackingDensity
        The horizontal sections' packing density (dimensionless).
    grid : HorizontalGrid
        Their grid (cell edges in m).
    path : str or Path
        The PNG file to write.
    impeller : (vertices, triangles), optional
        The impeller in the blade frame (m), outlined at mid-slab.
    bowl_radius : float, optional
        The bowl's radius (m).

    Returns
    -------
    str or Path
        ``path``, the PNG written.
    """
    fig, axes = _grid_axes(grid.n_slabs)
    for s, ax in enumerate(axes):
        m = ax.pcolormesh(grid.x_edges * MM, grid.z_edges * MM, pd.density[s].T, vmin=0, vmax=0.75,
                          cmap="magma")
        _bowl_circle(ax, bowl_radius)
        _impeller_xz(ax, impeller, grid.y_centres[s], color="c", lw=0.8, zorder=3)
        ax.set_title(f"{grid.y_edges[s] * MM:.1f}-{grid.y_edges[s + 1] * MM:.1f} mm", fontsize=9)
        ax.set_xlabel("x (mm)", fontsize=8)
        ax.set_ylabel("z (mm)", fontsize=8)
    fig.colorbar(m, cax=fig.add_axes([0.89, 0.15, 0.015, 0.7]), label="packing density (Eq. 18)")
    fig.suptitle(f"Packing density, horizontal sections (bed mean {pd.mean:.3f})")
    return _save(fig, path)


def plot_packing_vertical(pd, grid, path):
    """Fig. 13: Eq. 18 packing density in every folded wedge.

    Parameters
    ----------
    pd : PackingDensity
        The vertical sections' packing density (dimensionless).
    grid : VerticalGrid
        Their grid (radii and heights in m, wedges in degrees).
    path : str or Path
        The PNG file to write.

    Returns
    -------
    str or Path
        ``path``, the PNG written.
    """
    fig, axes = _grid_axes(grid.n_wedges, size=2.8)
    e = grid.wedge_edges_deg
    for k, ax in enumerate(axes):
        m = ax.pcolormesh(grid.r_edges * MM, grid.y_edges * MM, pd.density[k].T, vmin=0, vmax=0.75,
                          cmap="magma")
        ax.set_title(f"{e[k]:.0f}-{e[k + 1]:.0f} deg behind blade", fontsize=8)
        ax.set_xlabel("r (mm)", fontsize=8)
        ax.set_ylabel("y (mm)", fontsize=8)
    fig.colorbar(m, cax=fig.add_axes([0.89, 0.15, 0.015, 0.7]), label="packing density (Eq. 18)")
    fig.suptitle("Packing density, vertical sections")
    return _save(fig, path)


def plot_tangential_profile(profile, path, omega=None, tip_radius=0.033):
    """Fig. 11: mean tangential velocity (Eq. 17) against radius at each height.

    Parameters
    ----------
    profile : TangentialProfile
        The profiles (m, m/s).
    path : str or Path
        The PNG file to write.
    omega : float, optional
        The impeller's angular speed (rad/s): its own speed omega * r up to the tip is drawn for scale.
    tip_radius : float, optional
        The blades' tip radius (m), the end of that line.

    Returns
    -------
    str or Path
        ``path``, the PNG written.
    """
    fig = Figure(figsize=(6.5, 4.5), layout="constrained")
    ax = fig.subplots()
    for k, h in enumerate(profile.heights):
        ax.plot(profile.r_centres * MM, profile.v_t[k], "o-", ms=3, label=f"{h * MM:.0f} mm")
    if omega is not None:
        r = np.linspace(0, tip_radius, 50)
        ax.plot(r * MM, omega * r, "k--", lw=0.8, label="impeller, omega r")
    ax.set_xlabel("radial distance (mm)")
    ax.set_ylabel("tangential velocity (m/s)")
    ax.legend(title="height", fontsize=8)
    ax.grid(alpha=0.3)
    return _save(fig, path)


def plot_near_wall(nw, path):
    """Fig. 7 companion: the camera cell's mean tangential velocity per save point.

    Its time-window means and the paper's simulated and measured values are drawn with it.

    Parameters
    ----------
    nw : NearWallVelocity
        The camera cell's result (m/s).
    path : str or Path
        The PNG file to write.

    Returns
    -------
    str or Path
        ``path``, the PNG written.
    """
    fig = Figure(figsize=(6.5, 4.0), layout="constrained")
    ax = fig.subplots()
    ax.plot(nw.time, nw.frame_mean, lw=0.8, color="0.5", label="window mean per save point")
    ax.axhline(nw.crossing_mean, color="C0", label=f"this run, per crossing {nw.crossing_mean:.3f} m/s")
    ax.axhline(nw.mean, color="C0", ls=":", label=f"this run, per sample {nw.mean:.3f} m/s")
    ax.axhline(PAPER_NEAR_WALL_SIMULATED, color="C1", ls="--",
               label=f"paper simulation {PAPER_NEAR_WALL_SIMULATED} m/s")
    ax.axhline(PAPER_NEAR_WALL_MEASURED, color="C2", ls="--",
               label=f"paper camera {PAPER_NEAR_WALL_MEASURED} m/s")
    ax.set_xlabel("time (s)")
    ax.set_ylabel("tangential velocity (m/s)")
    ax.legend(fontsize=8)
    return _save(fig, path)


def draw_snapshot(side, top, positions, velocities, impeller_mesh=None, angle=0.0, vmax=1.0,
                  bowl_radius=0.036, bowl_height=0.065, title=None):
    """Draw one save point as in Fig. 8: particles coloured by speed, side (x-y) and top (x-z).

    Parameters
    ----------
    side, top : matplotlib.axes.Axes
        The axes of the side view (seen from +z) and of the top view (seen from +y).
    positions, velocities : ndarray, shape (N, 3)
        Particle centres (m) and velocities (m/s).
    impeller_mesh : openmmdem.analysis.io.Mesh, optional
        Drawn turned by ``angle`` as a wire frame.
    angle : float, optional
        The impeller's angle (rad) at this save point.
    vmax : float
        Speed (m/s) at the top of the colour scale.
    bowl_radius, bowl_height : float
        Extent of the views, m.
    title : str, optional
        Title of the side view.

    Returns
    -------
    matplotlib.collections.PathCollection
        The top view's scatter (for a colour bar).
    """
    p = np.asarray(positions)
    speed = np.linalg.norm(velocities, axis=1)
    sc = None
    for ax, (i, j, lab) in ((side, (0, 1, "y")), (top, (0, 2, "z"))):
        # Painter's order: the side view is seen from +z, the top view from +y.
        order = np.argsort(p[:, 2]) if ax is side else np.argsort(p[:, 1])
        sc = ax.scatter(p[order, i] * MM, p[order, j] * MM, c=speed[order], s=1.5,
                        cmap="turbo", vmin=0, vmax=vmax, linewidths=0)
        if impeller_mesh is not None:
            tri = impeller_mesh.vertices_at(angle)[impeller_mesh.triangles]
            ax.add_collection(PolyCollection(tri[:, :, [i, j]] * MM, facecolors="none",
                                             edgecolors="k", linewidths=0.2))
        if ax is side:
            ax.set_xlim(-bowl_radius * MM, bowl_radius * MM)
            ax.set_ylim(0, bowl_height * MM)
            if title:
                ax.set_title(title, fontsize=9)
        else:
            _bowl_circle(ax, bowl_radius)
        ax.set_aspect("equal")
        ax.set_xlabel("x (mm)", fontsize=8)
        ax.set_ylabel(f"{lab} (mm)", fontsize=8)
    return sc


def plot_snapshots(snapshots, path, impeller_mesh=None, bowl_radius=0.036, bowl_height=0.065):
    """Fig. 8: particles coloured by speed, side (x-y) and top (x-z) projections.

    Parameters
    ----------
    snapshots : list of (float, ndarray, ndarray, float)
        Per picture: time (s), positions (N, 3) in m, velocities (N, 3) in m/s and the impeller's
        angle (rad).
    path : str or Path
        The PNG file to write.
    impeller_mesh : openmmdem.analysis.io.Mesh, optional
        Drawn at each angle.
    bowl_radius, bowl_height : float, optional
        Extent of the views (m).

    Returns
    -------
    str or Path
        ``path``, the PNG written.
    """
    n = len(snapshots)
    fig = Figure(figsize=(3.2 * n + 1.0, 6.4))
    fig.subplots_adjust(left=0.06, right=0.86, bottom=0.08, top=0.93, wspace=0.35, hspace=0.3)
    axes = fig.subplots(2, n, squeeze=False)
    vmax = max(np.linalg.norm(v, axis=1).max() for _, _, v, _ in snapshots) or 1.0
    for k, (t, p, v, a) in enumerate(snapshots):
        sc = draw_snapshot(axes[0, k], axes[1, k], p, v, impeller_mesh, a, vmax, bowl_radius, bowl_height,
                           title=f"t = {t:.3f} s")
    fig.colorbar(sc, cax=fig.add_axes([0.89, 0.15, 0.015, 0.7]), label="speed (m/s)")
    return _save(fig, path)


def plot_mixing(mixing, path):
    """The Lacey mixing index against time, with the random bed's +-2 sd band.

    Parameters
    ----------
    mixing : dict
        The result of :func:`~openmmdem.analysis.mixing.mixing_over_time` (times in s, indices
        dimensionless); one curve per labelling.
    path : str or Path
        The PNG file to write.

    Returns
    -------
    str or Path
        ``path``, the PNG written.
    """
    fig = Figure(figsize=(6.5, 4.0), layout="constrained")
    ax = fig.subplots()
    t = np.asarray(mixing["time"], float)
    for k, split in enumerate(s for s in ("plane", "height") if s in mixing):
        m = np.asarray(mixing[split]["M"], float)
        sd = np.asarray(mixing[split]["random_sd"], float)
        ax.plot(t, m, color=f"C{k}", label=f"{split} halves: {mixing['splits'][split]}")
        ax.fill_between(t, 1 - 2 * sd, 1 + 2 * sd, color=f"C{k}", alpha=0.15, lw=0)
    ax.axhline(1.0, color="0.4", ls="--", lw=0.8, label="random (shaded: +-2 sd of a random bed)")
    ax.axhline(0.0, color="0.4", ls=":", lw=0.8)
    ax.set_xlabel("time since the impeller started (s)")
    ax.set_ylabel("Lacey mixing index M")
    ax.set_title(f"cells of {mixing['cell_size'] * MM:g} mm, at least {mixing['n_min']} particles",
                 fontsize=9)
    ax.legend(fontsize=7)
    return _save(fig, path)


def plot_impeller_torque(loads, path):
    """The impeller's drive torque and power per save against time.

    Each point is the mean since the previous save; the window's mean and its +-2 SEM band are drawn.

    Parameters
    ----------
    loads : dict
        The result of :func:`~openmmdem.analysis.loads.impeller_loads` with its ``series`` (time s,
        torque N m, power W).
    path : str or Path
        The PNG file to write.

    Returns
    -------
    str or Path
        ``path``, the PNG written.
    """
    fig = Figure(figsize=(7.0, 5.0), layout="constrained")
    axes = fig.subplots(2, 1, sharex=True)
    t = np.asarray(loads["series"]["time"], float)
    for ax, key, label in ((axes[0], "torque_Nm", "drive torque (N m)"),
                           (axes[1], "power_W", "power (W)")):
        y = np.asarray(loads["series"][key], float)
        st = loads[key]
        ax.plot(t, y, lw=0.7, color="0.45", label="mean over each save interval")
        ax.axhline(st["mean"], color="C0",
                   label=f"mean {st['mean']:.4g} +- {st['sem']:.2g} (SEM, tau_int {st['tau_int_s']:.2g} s)")
        ax.axhspan(st["mean"] - 2 * st["sem"], st["mean"] + 2 * st["sem"], color="C0", alpha=0.2, lw=0)
        ax.set_ylabel(label)
        ax.legend(fontsize=7)
    axes[1].set_xlabel("time since the impeller started (s)")
    return _save(fig, path)
