"""The paper's section 4 (and the LDA comparison it quotes), statement by statement.

:func:`paper_observations` turns the analysis arrays -- the tangential velocity profiles of
Fig. 11 (:mod:`.profiles`) and the vertical wedge sections of Figs. 10 and 13 with their packing
density (:mod:`.sections`, :mod:`.packing`) -- into one entry per statement: the statement, what
was measured, the threshold and whether it holds.  The wedge grid's height cells are the
horizontal slabs of Figs. 9 and 12 (both 4.5 mm from the floor), so the horizontal statements are
measured on the same cells, pooled over wedges.

Thresholds are fixed here, before looking at any run, and stated in each entry; they test the
*shape* the paper describes (where a maximum lies, the sign of a mean, a rank correlation), not
its numbers.  Rank correlations are Spearman's rho over the bins that hold data.

Applicability: the paper's bed (18,000 beads, about 30 mm at rest) covers the 18 mm blade tops.
``bed_height`` is measured at the start of the main run; a statement about heights above it
(or, for 42 and 54 mm and the trends with height, any statement about the bed above the blades)
holds only for a bed that covers the blade tops, and is reported "not applicable at this fill"
otherwise, with its measured value still given.  A statement whose bins hold too few samples is
"too few samples".  Statements assume the impeller turns forwards (positive speed), as the paper's.
"""
from __future__ import annotations

import math

import numpy as np

__all__ = ["paper_observations", "bed_height", "BLADE_TOP", "HOLDS", "FAILS", "NOT_APPLICABLE",
           "TOO_FEW"]

BLADE_TOP = 0.018            # m, the blades' top (Fig. 11's 18 mm)
HOLDS, FAILS = "holds", "does not hold"
NOT_APPLICABLE, TOO_FEW = "not applicable at this fill", "too few samples"

OUTER_FRACTION = 0.25        # "just inside the wall" / "until near the wall": the outer quarter of R
RISE_RHO = 0.8               # "rises with radius": Spearman rho(r, v_t) >= 0.8 inside the peak
FALL_RHO = -0.5              # "falls towards the wall": rho(r, v_t) <= -0.5
OUTER_ONLY = 0.5             # "only in the outer region": no bin with data inside R/2
HEIGHT_RHO = -0.8            # "packing falls with height": rho(height, PD) <= -0.8
WAKE_RATIO = 0.9             # "low-packing wake": 0-20 deg behind the blades <= 0.9 x the ring
FRONT_DEG = 30.0             # "immediately in front of the blade": the 30 deg before it
MIN_SLAB_FRACTION = 0.01     # a slab "holds particles" with >= 1% of the fullest slab's samples


def bed_height(positions, radii, quantile=0.95):
    """The bed's height: below which a fraction ``quantile`` of the particles' tops lie.

    Parameters
    ----------
    positions : (N, 3) array_like
        Particle centres (m), floor at y = 0.
    radii : (N,) array_like
        Particle radii (m).
    quantile : float, optional
        The fraction of particle tops (y + r) below the height.

    Returns
    -------
    float
        The height (m).
    """
    p = np.asarray(positions, float)
    return float(np.quantile(p[:, 1] + np.asarray(radii, float), quantile))


def _spearman(x, y):
    from scipy.stats import spearmanr
    if len(x) < 3:
        return math.nan
    rho = spearmanr(x, y).statistic
    return float(rho) if np.isfinite(rho) else math.nan


def _entry(key, figure, statement, measured, threshold, ok, applicable=True, enough=True):
    if not enough:
        status, holds = TOO_FEW, None
    elif not applicable:
        status, holds = NOT_APPLICABLE, None
    else:
        status, holds = (HOLDS if ok else FAILS), bool(ok)
    return {"id": key, "figure": figure, "statement": statement, "measured": measured,
            "threshold": threshold, "holds": holds, "status": status}


def _part(h, measured, ok, applicable, enough):
    """One height of a statement made of heights."""
    e = _entry(f"h{h * 1e3:g}mm", "", "", measured, "", ok, applicable, enough)
    return {k: e[k] for k in ("id", "measured", "holds", "status")}


def _combine(parts):
    """Status of a statement made of parts (e.g. heights): fails if any applicable part fails;
    holds only if every part holds; otherwise not applicable / too few samples."""
    st = [p["status"] for p in parts]
    if FAILS in st:
        return FAILS
    if all(s == HOLDS for s in st):
        return HOLDS
    return NOT_APPLICABLE if NOT_APPLICABLE in st else TOO_FEW


def _combined_entry(key, figure, statement, parts, threshold):
    status = _combine(parts)
    holds = True if status == HOLDS else False if status == FAILS else None
    return {"id": key, "figure": figure, "statement": statement, "measured": parts,
            "threshold": threshold, "holds": holds, "status": status}


class _Fields:
    """The arrays the statements read, with the pooling helpers."""

    def __init__(self, profile, vsec, vpd, omega, bowl_radius, bed, blade_top):
        self.R, self.omega, self.bed, self.blade_top = float(bowl_radius), float(omega), float(bed), blade_top
        self.paper_bed = self.bed >= blade_top
        self.h = np.asarray(profile.heights, float)
        self.r = np.asarray(profile.r_centres, float)
        self.dr = float(profile.r_edges[1] - profile.r_edges[0])
        self.vt = np.asarray(profile.v_t, float)
        self.pcount = np.asarray(profile.count, float)
        g = vsec.grid
        self.wedges = np.asarray(g.wedge_edges_deg, float)
        self.vr_c = np.asarray(g.r_centres, float)
        self.vy_c = np.asarray(g.y_centres, float)
        self.count = np.asarray(vsec.count, float)
        self.mean = {k: np.nan_to_num(np.asarray(v, float)) for k, v in vsec.mean.items()}
        self.pvol = np.asarray(vsec.volume_sum, float) / max(vsec.n_frames, 1)
        self.free = np.asarray(vpd.volumes.free, float)
        self.ok = ~np.isnan(np.asarray(vpd.density, float))   # cells open enough for Eq. 18

    # -- profile helpers
    def height_index(self, h):
        k = np.flatnonzero(np.abs(self.h - h) < 1e-6)
        return int(k[0]) if len(k) else None

    def applicable(self, h):
        return self.paper_bed or h <= self.bed

    def valid(self, k):
        return ~np.isnan(self.vt[k])

    # -- wedge-section helpers (masks of the (W, R, Y) grid)
    def mask(self, wedge_deg=None, y_max=None, y_min=None, r_min=None):
        W, Rv, Y = self.count.shape
        m = np.ones((W, Rv, Y), bool)
        if wedge_deg is not None:
            lo, hi = wedge_deg
            wc = 0.5 * (self.wedges[1:] + self.wedges[:-1])
            m &= ((wc > lo) & (wc < hi))[:, None, None]
        if y_max is not None:
            m &= (self.vy_c < y_max)[None, None, :]
        if y_min is not None:
            m &= (self.vy_c >= y_min)[None, None, :]
        if r_min is not None:
            m &= (self.vr_c >= r_min)[None, :, None]
        return m

    def packing(self, m):
        m = m & self.ok
        f = self.free[m].sum()
        return float(self.pvol[m].sum() / f) if f > 0 else math.nan

    def samples(self, m):
        return int(self.count[m].sum())

    def mean_of(self, key, m):
        c = self.count[m]
        return float((c * self.mean[key][m]).sum() / c.sum()) if c.sum() > 0 else math.nan

    def blade_speed_fraction(self, m):
        """Count-weighted mean of lab v_t / (omega r) over the cells of ``m`` (lab v_t from the
        blade-relative one plus omega r at the cell's centre radius)."""
        r = np.broadcast_to(self.vr_c[None, :, None], self.count.shape)[m]
        c = self.count[m]
        f = 1.0 + self.mean["v_t"][m] / (self.omega * r)
        return float((c * f).sum() / c.sum()) if c.sum() > 0 else math.nan


# ---------------------------------------------------------------------------- Fig. 11

def _peak_at_blade_top(F):
    best = None
    for k in range(len(F.h)):
        v = np.where(F.valid(k), F.vt[k], -np.inf)
        j = int(np.argmax(v))
        if np.isfinite(v[j]) and (best is None or v[j] > best[2]):
            best = (k, j, float(v[j]))
    enough = best is not None
    meas, ok = {}, False
    if enough:
        k, j, v = best
        outermost = int(np.flatnonzero(F.valid(k))[-1])
        meas = {"height_of_maximum": float(F.h[k]), "radius_of_maximum": float(F.r[j]),
                "distance_from_wall": F.R - float(F.r[j]), "v_t_maximum": v,
                "is_the_wall_bin": j == outermost}
        ok = (abs(F.h[k] - F.blade_top) < 1e-6 and F.R - F.r[j] <= OUTER_FRACTION * F.R
              and j != outermost)
    return _entry("fig11_peak_just_inside_wall_at_blade_top", "Fig. 11",
                  "The maximum mean tangential velocity lies just inside the bowl wall at a height "
                  "of 18 mm, the top of the blades.", meas,
                  f"the largest v_t of all profiles is in the {F.blade_top * 1e3:g} mm profile, within "
                  f"{OUTER_FRACTION:g} R of the wall, and not in the bin next to the wall",
                  ok, applicable=F.paper_bed, enough=enough)


def _rises_with_radius(F, heights=(0.006, 0.018, 0.030)):
    parts = []
    for h in heights:
        k = F.height_index(h)
        ok = enough = False
        meas = {"height": h}
        if k is not None:
            good = np.flatnonzero(F.valid(k))
            if len(good):
                j = good[np.argmax(F.vt[k, good])]
                inside = good[good <= j]
                rho = _spearman(F.r[inside], F.vt[k, inside])
                meas.update(radius_of_peak=float(F.r[j]), distance_of_peak_from_wall=F.R - float(F.r[j]),
                            spearman_rho_inside_peak=rho, bins_inside_peak=int(len(inside)))
                enough = len(inside) >= 3
                ok = enough and rho >= RISE_RHO and F.R - F.r[j] <= OUTER_FRACTION * F.R
        parts.append(_part(h, meas, ok, F.applicable(h), enough))
    return _combined_entry("fig11_rises_with_radius_low", "Fig. 11",
                           "At heights of 6, 18 and 30 mm the tangential velocity increases with "
                           "radial distance from the centre (until near the wall).", parts,
                           f"at each height: Spearman rho(r, v_t) >= {RISE_RHO:g} over the bins inside "
                           f"the profile's maximum (at least 3), and that maximum within "
                           f"{OUTER_FRACTION:g} R of the wall")


def _upper_outer_only(F, heights=(0.042, 0.054)):
    parts = []
    for h in heights:
        k = F.height_index(h)
        ok = enough = False
        meas = {"height": h}
        if k is not None:
            good = np.flatnonzero(F.valid(k))
            if len(good):
                rho = _spearman(F.r[good], F.vt[k, good])
                meas.update(innermost_radius_with_data=float(F.r[good[0]]), spearman_rho=rho,
                            bins_with_data=int(len(good)))
                enough = len(good) >= 3
                ok = enough and F.r[good[0]] >= OUTER_ONLY * F.R and rho <= FALL_RHO
        parts.append(_part(h, meas, ok, F.paper_bed, enough))
    return _combined_entry("fig11_upper_heights_outer_only_falling", "Fig. 11",
                           "At heights of 42 and 54 mm particles are only in the outer region of the "
                           "bowl, and their tangential velocity is greatest towards the centre and "
                           "smallest towards the wall.", parts,
                           f"at each height: no bin with data inside {OUTER_ONLY:g} R, and Spearman "
                           f"rho(r, v_t) <= {FALL_RHO:g} over at least 3 bins")


def _drop_at_wall(F):
    parts = []
    for k, h in enumerate(F.h):
        good = np.flatnonzero(F.valid(k))
        wall = len(F.r) - 1                       # the bin whose centres touch the wall
        ok = enough = False
        meas = {"height": float(h)}
        if wall in good:
            inner = [j for j in (wall - 1, wall - 2) if j in good]
            if inner:
                enough = True
                v_in = float(np.max(F.vt[k, inner]))
                meas.update(v_t_wall_bin=float(F.vt[k, wall]), v_t_next_bins_max=v_in)
                ok = F.vt[k, wall] < v_in
        parts.append(_part(float(h), meas, ok, F.applicable(h), enough))
    return _combined_entry("fig11_drop_next_to_wall", "Fig. 11",
                           "Every tangential velocity profile, whatever its height, shows a reduced "
                           "velocity next to the bowl wall.", parts,
                           f"at each height with data: v_t in the bin next to the wall (the outer "
                           f"{F.dr * 1e3:g} mm) below the larger of the two bins inside it")


def _slower_above_blade_top(F):
    k18 = F.height_index(F.blade_top)
    meas, ok, enough = {}, False, False
    if k18 is not None and F.valid(k18).any():
        top = float(np.nanmax(F.vt[k18]))
        above = {float(h): float(np.nanmax(F.vt[k])) for k, h in enumerate(F.h)
                 if h > F.blade_top and F.valid(k).any()}
        meas = {"max_v_t_at_blade_top": top, "max_v_t_above": above}
        enough = bool(above)
        ok = enough and all(v < top for v in above.values())
    return _entry("fig11_slower_above_blade_top", "Fig. 11",
                  "Above the blade tops (18 mm) the tangential velocities have reduced magnitude.",
                  meas, "the maximum of every profile above 18 mm is below the 18 mm profile's maximum",
                  ok, applicable=F.paper_bed, enough=enough)


# ---------------------------------------------------------------------------- Figs. 9, 10

def _tangential_major(F):
    c = F.count
    w = c.sum()
    rms = {k: float(math.sqrt((c * F.mean[k] ** 2).sum() / w)) if w > 0 else math.nan
           for k in ("v_t", "v_r", "v_y")}
    ok = w > 0 and rms["v_t"] > rms["v_r"] and rms["v_t"] > rms["v_y"]
    return _entry("fig9_tangential_is_the_major_component", "Fig. 9",
                  "The major component of the particles' blade-relative velocity is tangential.",
                  {"cell_rms_blade_relative": rms},
                  "the sample-weighted RMS over cells of the mean blade-relative v_t exceeds those of "
                  "v_r and v_y", ok, enough=w > 0)


def _slower_than_blade(F):
    all_cells = np.ones(F.count.shape, bool)
    v = F.mean_of("v_t", all_cells)
    return _entry("fig9_slower_than_the_blade", "Fig. 9",
                  "The particles move slower than the impeller's blade.",
                  {"mean_blade_relative_v_t": v,
                   "mean_fraction_of_blade_speed": F.blade_speed_fraction(all_cells)},
                  "the sample-weighted mean blade-relative v_t is negative",
                  v < 0, enough=np.isfinite(v))


def _fastest_in_front(F):
    n_w = len(F.wedges) - 1
    frac = [F.blade_speed_fraction(F.mask((F.wedges[i], F.wedges[i + 1]), y_max=F.blade_top))
            for i in range(n_w)]
    enough = bool(np.isfinite(frac).any())
    i = int(np.nanargmax(frac)) if enough else 0
    span = F.wedges[-1]
    ok = enough and F.wedges[i] >= span - FRONT_DEG - 1e-9
    return _entry("fig9_fastest_in_front_of_blade", "Fig. 9",
                  "In the lower sections the largest particle velocities are immediately in front "
                  "of the blades, where particles move at about the blade's speed.",
                  {"wedges_deg_behind_blade": F.wedges.tolist(), "fraction_of_blade_speed": frac,
                   "fastest_wedge_deg_behind": [float(F.wedges[i]), float(F.wedges[i + 1])]},
                  f"below {F.blade_top * 1e3:g} mm, the wedge with the largest mean lab v_t / (omega r) "
                  f"lies within the {FRONT_DEG:g} deg before the blade", ok, enough=enough)


PAPER_WEDGES = {"0-10": (0.0, 10.0), "40-50": (40.0, 50.0), "80-90": (80.0, 90.0)}


def _vertical_motion(F):
    v = {k: F.mean_of("v_y", F.mask(w)) for k, w in PAPER_WEDGES.items()}
    enough = all(np.isfinite(x) for x in v.values())
    ok = enough and v["0-10"] < 0 and v["40-50"] < 0 and v["80-90"] > 0
    return _entry("fig10_down_behind_up_before", "Fig. 10",
                  "In the sections behind the blade (0-10 and 40-50 deg) the motion is mainly "
                  "downwards; in the section before it (80-90 deg) mainly upwards.",
                  {"mean_v_y_by_wedge_deg_behind": v},
                  "sample-weighted mean v_y negative in 0-10 and 40-50 deg, positive in 80-90 deg",
                  ok, enough=enough)


def _radial_recirculation(F):
    parts = {}
    for k, w in PAPER_WEDGES.items():
        m = F.mask(w)
        c = F.count[m]
        if c.sum() == 0:
            parts[k] = {"median_height": math.nan, "v_r_upper": math.nan, "v_r_lower": math.nan}
            continue
        y = np.broadcast_to(F.vy_c[None, None, :], F.count.shape)[m]
        order = np.argsort(y)
        cum = np.cumsum(c[order])
        y_med = float(y[order][np.searchsorted(cum, 0.5 * cum[-1])])
        parts[k] = {"median_height": y_med,
                    "v_r_upper": F.mean_of("v_r", m & F.mask(y_min=y_med + 1e-9)),
                    "v_r_lower": F.mean_of("v_r", m & F.mask(y_max=y_med + 1e-9))}
    vals = [x for p in parts.values() for x in (p["v_r_upper"], p["v_r_lower"])]
    enough = all(np.isfinite(vals))
    ok = enough and all(p["v_r_upper"] < 0 < p["v_r_lower"] for p in parts.values())
    return _entry("fig10_radial_recirculation", "Fig. 10",
                  "The radial motion recirculates: towards the centre at the top, towards the wall "
                  "at the bottom (in each of the three vertical sections).", parts,
                  "in each section, sample-weighted mean v_r negative in the cells above the "
                  "section's median sample height and positive in those at or below it",
                  ok, enough=enough)


# ---------------------------------------------------------------------------- Figs. 12, 13

def _packing_falls_with_height(F):
    W, Rv, Y = F.count.shape
    pd = np.array([F.packing(F.mask(y_min=F.vy_c[j] - 1e-9, y_max=F.vy_c[j] + 1e-9)) for j in range(Y)])
    n = F.count.sum(axis=(0, 1))
    full = (n >= MIN_SLAB_FRACTION * n.max()) & np.isfinite(pd) if n.max() > 0 else np.zeros(Y, bool)
    rho = _spearman(F.vy_c[full], pd[full])
    enough = full.sum() >= 3
    ok = enough and rho <= HEIGHT_RHO and int(np.nanargmax(np.where(full, pd, np.nan))) == int(np.flatnonzero(full)[0])
    return _entry("fig12_packing_falls_with_height", "Fig. 12",
                  "The packing density is highest in the bottom section and falls with height.",
                  {"slab_centres": F.vy_c[full].tolist(), "slab_packing_density": pd[full].tolist(),
                   "spearman_rho": rho},
                  f"over the 4.5 mm slabs holding particles (>= {MIN_SLAB_FRACTION:g} of the fullest "
                  f"slab's samples): the bottom one has the largest packing density and Spearman "
                  f"rho(height, packing) <= {HEIGHT_RHO:g}", ok, applicable=F.paper_bed, enough=enough)


def _wake_behind_blades(F):
    ring = F.packing(F.mask(y_max=F.blade_top))
    wake = F.packing(F.mask((0.0, 20.0), y_max=F.blade_top))
    enough = np.isfinite(ring) and np.isfinite(wake) and ring > 0
    ratio = wake / ring if enough else math.nan
    return _entry("fig12_wake_behind_blades", "Figs. 12a, b",
                  "At the heights of the blades a region of low packing density lies behind each "
                  "blade.", {"packing_0_20_deg_behind": wake, "packing_blade_heights": ring,
                             "ratio": ratio},
                  f"below {F.blade_top * 1e3:g} mm, the packing density 0-20 deg behind the blades is at "
                  f"most {WAKE_RATIO:g} x that of all wedges", enough and ratio <= WAKE_RATIO,
                  enough=enough)


def _densest_before_blade(F):
    pd = {k: F.packing(F.mask(w)) for k, w in PAPER_WEDGES.items()}
    enough = all(np.isfinite(x) for x in pd.values())
    ok = enough and pd["80-90"] > pd["0-10"] and pd["80-90"] > pd["40-50"]
    return _entry("fig13_densest_before_blade", "Fig. 13c",
                  "The vertical section immediately before the blade (80-90 deg behind the previous "
                  "one) has the highest packing density.", {"packing_by_wedge_deg_behind": pd},
                  "packing density of the 80-90 deg section above those of 0-10 and 40-50 deg",
                  ok, enough=enough)


# ---------------------------------------------------------------------------- LDA (Darelius et al.)

def _near_wall_upward(F):
    m = F.mask(r_min=F.vr_c[-1] - 1e-9)
    v = F.mean_of("v_y", m)
    return _entry("lda_near_wall_moves_upward", "LDA comparison",
                  "Near the wall the particles move upwards (the roping regime the LDA saw).",
                  {"mean_v_y_outer_cells": v, "outer_cell_inner_radius": float(F.vr_c[-1] - 0.5 * (F.vr_c[1] - F.vr_c[0]))},
                  "sample-weighted mean v_y of the outermost radial cells (all wedges and heights) "
                  "positive", v > 0, enough=np.isfinite(v))


def _near_wall_values(F, k):
    outer = F.r >= F.R - 2 * F.dr
    c = F.pcount[k, outer]
    v = np.nan_to_num(F.vt[k, outer])
    ok = ~np.isnan(F.vt[k, outer])
    return float((c[ok] * v[ok]).sum() / c[ok].sum()) if c[ok].sum() > 0 else math.nan


def _near_wall_falls_with_height(F):
    vals = {float(h): _near_wall_values(F, k) for k, h in enumerate(F.h) if h >= F.blade_top - 1e-9}
    vals = {h: v for h, v in vals.items() if np.isfinite(v)}
    hs = sorted(vals)
    enough = len(hs) >= 2
    ok = enough and all(vals[b] < vals[a] for a, b in zip(hs, hs[1:]))
    return _entry("lda_near_wall_vt_falls_with_height", "LDA comparison",
                  "Near the wall the tangential velocity decreases with height above the blade tops.",
                  {"near_wall_v_t_by_height": vals},
                  f"the sample-weighted v_t of the outer {2 * F.dr * 1e3:g} mm decreases from each "
                  "profile height (18 mm and up, with data) to the next", ok,
                  applicable=F.paper_bed, enough=enough)


def _rises_away_from_wall(F):
    n = len(F.r)
    s = {"wall_bin": [0.0, 0.0], "next_bin": [0.0, 0.0]}
    for k, h in enumerate(F.h):
        if not F.applicable(h):
            continue
        for name, j in (("wall_bin", n - 1), ("next_bin", n - 2)):
            if not np.isnan(F.vt[k, j]):
                s[name][0] += F.pcount[k, j] * F.vt[k, j]
                s[name][1] += F.pcount[k, j]
    v = {k: (a / b if b > 0 else math.nan) for k, (a, b) in s.items()}
    enough = all(np.isfinite(x) for x in v.values())
    return _entry("lda_velocity_rises_away_from_wall", "LDA comparison",
                  "The particles' velocity increases with small distances away from the bowl wall.",
                  {"v_t_wall_bin": v["wall_bin"], "v_t_next_bin": v["next_bin"]},
                  f"pooled over the profile heights within the bed: v_t of the bin {F.dr * 1e3:g}-"
                  f"{2 * F.dr * 1e3:g} mm from the wall above that of the bin next to it",
                  enough and v["next_bin"] > v["wall_bin"], enough=enough)


_STATEMENTS = (_peak_at_blade_top, _rises_with_radius, _upper_outer_only, _drop_at_wall,
               _slower_above_blade_top, _tangential_major, _slower_than_blade, _fastest_in_front,
               _vertical_motion, _radial_recirculation, _packing_falls_with_height,
               _wake_behind_blades, _densest_before_blade, _near_wall_upward,
               _near_wall_falls_with_height, _rises_away_from_wall)


def paper_observations(profile, vsec, vpd, *, omega, bowl_radius, bed_height, blade_top=BLADE_TOP):
    """One entry per statement of section 4, measured on a run's results.

    Parameters
    ----------
    profile : TangentialProfile
        The tangential-velocity profiles (m, m/s).
    vsec : SectionAverages
        The vertical wedge sections (m/s).
    vpd : PackingDensity
        Their packing density.
    omega : float
        The impeller's mean angular speed (rad/s).
    bowl_radius : float
        The bowl's radius (m).
    bed_height : float
        The bed's height at the start of the main run (m, :func:`bed_height`).
    blade_top : float, optional
        The blades' top above the floor (m).

    Returns
    -------
    list of dict
        id, figure, statement, measured, threshold, holds (True, False or None) and status
        ("holds", "does not hold", "not applicable at this fill" or "too few samples").
    """
    if not omega > 0:
        return [{"id": "all", "statement": "section 4", "measured": {"omega": float(omega)},
                 "threshold": "the statements describe an impeller turning forwards",
                 "holds": None, "status": "not applicable: the impeller does not turn forwards"}]
    F = _Fields(profile, vsec, vpd, omega, bowl_radius, bed_height, blade_top)
    return [f(F) for f in _STATEMENTS]


def observations_table(entries):
    """Count the statuses of the observation entries.

    Parameters
    ----------
    entries : list of dict
        The result of :func:`paper_observations`.

    Returns
    -------
    dict
        status -> number of entries.
    """
    out = {}
    for e in entries:
        out[e["status"]] = out.get(e["status"], 0) + 1
    return out
