"""Section 4's statements on synthetic fields that satisfy each of them, and on fields that break
one at a time; applicability at a low fill; and the statements on a synthetic run directory."""
import os
import sys

import numpy as np
import pytest

sys.path.insert(0, os.path.dirname(__file__))
import synthetic_run as syn  # noqa: E402

from openmmdem.analysis import analyze_run  # noqa: E402
from openmmdem.analysis.cutcell import CutCellVolumes  # noqa: E402
from openmmdem.analysis.grids import VerticalGrid  # noqa: E402
from openmmdem.analysis.observations import (FAILS, HOLDS, NOT_APPLICABLE, TOO_FEW,  # noqa: E402
                                             paper_observations)
from openmmdem.analysis.packing import PackingDensity  # noqa: E402
from openmmdem.analysis.profiles import PAPER_HEIGHTS, TangentialProfile  # noqa: E402
from openmmdem.analysis.sections import SectionAverages  # noqa: E402

R, OMEGA = 0.036, syn.omega_of(250.0)
MM = 1e-3


def _profile():
    """Fig. 11 as the paper describes it (values in m/s)."""
    edges = np.arange(19) * 2 * MM
    r = 0.5 * (edges[1:] + edges[:-1])
    shape = np.where(r <= 29 * MM, r / (29 * MM), 1 - 0.25 * (r - 29 * MM) / (6 * MM))
    vt = np.full((5, 18), np.nan)
    for k, (amp, r0) in enumerate([(0.6, 5), (0.65, 5), (0.5, 15)]):
        vt[k] = np.where(r >= r0 * MM, amp * shape, np.nan)
    vt[3] = np.where(r >= 23 * MM, 0.35 - (r - 23 * MM) * 0.15 / (12 * MM), np.nan)
    vt[4] = np.where(r >= 27 * MM, 0.30 - (r - 27 * MM) * 0.15 / (8 * MM), np.nan)
    count = np.where(np.isnan(vt), 0, 100)
    return TangentialProfile(np.array(PAPER_HEIGHTS), 4.5 * MM, edges, r, count, vt, vt * 0 + r, 10)


def _sections():
    """Figs. 10, 12 and 13 as the paper describes them, on the default 10-degree wedges."""
    g = VerticalGrid()
    W, Rv, Y = g.shape
    w = np.arange(W)[:, None, None]
    ir = np.arange(Rv)[None, :, None]
    j = np.arange(Y)[None, None, :]
    y = g.y_centres[None, None, :]
    rc = np.broadcast_to(g.r_centres[None, :, None], (W, Rv, Y))
    pd = np.where(y < 40 * MM, 0.6 - 0.02 * j, 0.0) * np.ones((W, Rv, 1))
    pd = pd * np.where((w < 2) & (y < 18 * MM), 0.7, 1.0) * np.where(w == 8, 1.1, 1.0)
    count = np.round(pd * 1000)
    v_y = np.where(w < 5, -0.1, np.where(w == 8, 0.1, 0.0)) * np.ones((1, Rv, Y))
    v_y = np.where(ir == Rv - 1, 0.1, v_y)
    v_r = np.where(j <= 4, 0.05, -0.05) * np.ones((W, Rv, 1))
    frac = np.where((w == W - 1) & (y < 18 * MM), 0.9, 0.5) * np.ones((1, Rv, 1))
    v_t = -(1 - frac) * OMEGA * rc
    vol = np.full((W, Rv, Y), 1e-7)
    return g, count, pd, vol, {"v_t": v_t, "v_r": v_r, "v_y": v_y}


def _build(profile=None, sections=None):
    g, count, pd, vol, mean = sections or _sections()
    mean = {k: np.where(count > 0, v, np.nan) for k, v in mean.items()}
    for k in ("v_x", "v_z"):
        mean[k] = np.zeros(count.shape)
    vsec = SectionAverages(g, count.astype(np.int64), mean, pd * vol * 10, 10, 1)
    vpd = PackingDensity(pd, CutCellVolumes(vol, vol, 0 * vol, vol > 0), float(np.mean(pd)), 0.05)
    return profile or _profile(), vsec, vpd


def _by_id(entries):
    return {e["id"]: e for e in entries}


def _run(bed=0.03, **kw):
    return _by_id(paper_observations(*_build(**kw), omega=OMEGA, bowl_radius=R, bed_height=bed))


IDS = ["fig11_peak_just_inside_wall_at_blade_top", "fig11_rises_with_radius_low",
       "fig11_upper_heights_outer_only_falling", "fig11_drop_next_to_wall",
       "fig11_slower_above_blade_top", "fig9_tangential_is_the_major_component",
       "fig9_slower_than_the_blade", "fig9_fastest_in_front_of_blade",
       "fig10_down_behind_up_before", "fig10_radial_recirculation",
       "fig12_packing_falls_with_height", "fig12_wake_behind_blades", "fig13_densest_before_blade",
       "lda_near_wall_moves_upward", "lda_near_wall_vt_falls_with_height",
       "lda_velocity_rises_away_from_wall"]


def test_a_field_as_the_paper_describes_satisfies_every_statement():
    obs = _run()
    assert list(obs) == IDS
    for key, e in obs.items():
        assert e["status"] == HOLDS and e["holds"] is True, (key, e)
        assert e["statement"] and e["threshold"] and e["figure"]


def _profile_with(fn):
    p = _profile()
    fn(p.v_t, p.r_centres)
    p.count[np.isnan(p.v_t)] = 0
    return p


def _sections_with(fn):
    s = list(_sections())
    fn(s)
    return tuple(s)


def _flat_wall(v, r):            # no drop next to the wall at 6 mm
    v[0, -1] = np.max(v[0, -3:-1]) + 0.01


def _peak_at_6mm(v, r):
    v[0] *= 1.2


def _peak_at_the_wall(v, r):     # every profile rises to the wall
    for k in range(3):
        ok = ~np.isnan(v[k])
        v[k, ok] = np.linspace(0.1, 0.7 - 0.05 * k, ok.sum())


def _falls_at_6mm(v, r):
    ok = ~np.isnan(v[0])
    v[0, ok] = v[0, ok][::-1]


def _upper_reaches_centre(v, r):
    v[3] = 0.35 - r * 0.15 / R


def _upper_rising(v, r):
    ok = ~np.isnan(v[4])
    v[4, ok] = np.linspace(0.1, 0.3, ok.sum())


def _fast_at_30mm(v, r):
    v[2] = v[1] * 1.05
    v[1] *= 0.9


def _near_wall_rises_with_height(v, r):
    v[3, -2:] = 0.6


def _away_from_wall(v, r):
    v[:, -1] = v[:, -2] * 1.2


def _no_tangential(s):
    s[4]["v_t"] = s[4]["v_t"] * 0.01


def _faster_than_blade(s):
    s[4]["v_t"] = -s[4]["v_t"]


def _fastest_behind(s):
    s[4]["v_t"] = s[4]["v_t"].copy()
    s[4]["v_t"][1] *= 0.01


def _up_behind(s):
    s[4]["v_y"] = s[4]["v_y"].copy()
    s[4]["v_y"][0] = 0.1


def _no_recirculation(s):
    s[4]["v_r"] = np.abs(s[4]["v_r"])


def _packing_rises(s):
    s[2] = s[2][:, :, ::-1].copy()
    s[1] = np.round(s[2] * 1000)


def _no_wake(s):
    s[2] = s[2].copy()
    s[2][:2] /= 0.7


def _densest_behind(s):
    s[2] = s[2].copy()
    s[2][4] *= 1.3


def _near_wall_down(s):
    s[4]["v_y"] = s[4]["v_y"].copy()
    s[4]["v_y"][:, -1] = -0.1


VIOLATIONS = [
    ("fig11_drop_next_to_wall", _flat_wall, None),
    ("fig11_peak_just_inside_wall_at_blade_top", _peak_at_6mm, None),
    ("fig11_peak_just_inside_wall_at_blade_top", _peak_at_the_wall, None),
    ("fig11_rises_with_radius_low", _falls_at_6mm, None),
    ("fig11_upper_heights_outer_only_falling", _upper_reaches_centre, None),
    ("fig11_upper_heights_outer_only_falling", _upper_rising, None),
    ("fig11_slower_above_blade_top", _fast_at_30mm, None),
    ("lda_near_wall_vt_falls_with_height", _near_wall_rises_with_height, None),
    ("lda_velocity_rises_away_from_wall", _away_from_wall, None),
    ("fig9_tangential_is_the_major_component", None, _no_tangential),
    ("fig9_slower_than_the_blade", None, _faster_than_blade),
    ("fig9_fastest_in_front_of_blade", None, _fastest_behind),
    ("fig10_down_behind_up_before", None, _up_behind),
    ("fig10_radial_recirculation", None, _no_recirculation),
    ("fig12_packing_falls_with_height", None, _packing_rises),
    ("fig12_wake_behind_blades", None, _no_wake),
    ("fig13_densest_before_blade", None, _densest_behind),
    ("lda_near_wall_moves_upward", None, _near_wall_down),
]


@pytest.mark.parametrize("key,prof,sec", VIOLATIONS, ids=[f"{v[0]}-{(v[1] or v[2]).__name__}"
                                                          for v in VIOLATIONS])
def test_each_statement_fails_on_a_field_that_breaks_it(key, prof, sec):
    obs = _run(profile=_profile_with(prof) if prof else None,
               sections=_sections_with(sec) if sec else None)
    assert obs[key]["status"] == FAILS and obs[key]["holds"] is False, obs[key]


def test_a_low_fill_reports_the_bed_statements_not_applicable():
    obs = _run(bed=0.010)                 # the quick preset's ~1 cm bed, below the blade tops
    na = {k for k, e in obs.items() if e["status"] == NOT_APPLICABLE}
    assert na == {"fig11_peak_just_inside_wall_at_blade_top", "fig11_rises_with_radius_low",
                  "fig11_upper_heights_outer_only_falling", "fig11_drop_next_to_wall",
                  "fig11_slower_above_blade_top", "fig12_packing_falls_with_height",
                  "lda_near_wall_vt_falls_with_height"}
    for k in na:
        assert obs[k]["holds"] is None and obs[k]["measured"]        # still measured
    parts = _by_id(obs["fig11_rises_with_radius_low"]["measured"])
    assert parts["h6mm"]["status"] == HOLDS and parts["h18mm"]["status"] == NOT_APPLICABLE
    # a part that fails makes the statement fail even when others are not applicable
    bad = _by_id(paper_observations(*_build(profile=_profile_with(_falls_at_6mm)), omega=OMEGA,
                                    bowl_radius=R, bed_height=0.010))
    assert bad["fig11_rises_with_radius_low"]["status"] == FAILS


def test_empty_fields_give_too_few_samples_and_backwards_turning_is_not_applicable():
    p = _profile()
    p.v_t[:] = np.nan
    p.count[:] = 0
    obs = _run(profile=p)
    assert obs["fig11_peak_just_inside_wall_at_blade_top"]["status"] == TOO_FEW
    assert obs["fig11_drop_next_to_wall"]["status"] == TOO_FEW
    back = paper_observations(*_build(), omega=-OMEGA, bowl_radius=R, bed_height=0.03)
    assert len(back) == 1 and back[0]["holds"] is None


def test_solid_body_run_breaks_the_statements_about_relative_motion(tmp_path):
    # every particle turns with the impeller: no particle is slower than the blade, nothing
    # moves up or down, and the profiles rise to the wall (v_t = omega r) with no drop there
    syn.write_run(tmp_path, "solid_body", n_particles=3000, n_frames=12)
    obs = _by_id(analyze_run(tmp_path, figures_too=False).summary["paper_observations"])
    assert obs["fig9_slower_than_the_blade"]["status"] == FAILS
    assert obs["fig10_down_behind_up_before"]["status"] == FAILS
    assert obs["fig11_drop_next_to_wall"]["status"] == FAILS
    assert obs["lda_velocity_rises_away_from_wall"]["status"] == FAILS
    assert obs["fig11_peak_just_inside_wall_at_blade_top"]["status"] == FAILS   # the peak is at the wall


def test_the_profile_statements_follow_the_blade_top_on_another_impeller():
    """With 10 mm blades the profiles are at 1/3 to 3 blade tops (3.3 to 30 mm, profile_heights);
    the paper's statements at 6, 18 and 30 mm / 42 and 54 mm read the profiles at those fractions."""
    from dataclasses import replace

    from openmmdem.analysis.profiles import profile_heights
    heights = np.array(profile_heights(0.010, 0.065))
    profile = replace(_profile(), heights=heights)
    obs = _by_id(paper_observations(*_build(profile=profile), omega=OMEGA, bowl_radius=R, bed_height=0.03,
                                    blade_top=0.010))
    for key in ("fig11_rises_with_radius_low", "fig11_upper_heights_outer_only_falling"):
        assert obs[key]["status"] == HOLDS, (key, obs[key])
        assert [p["measured"]["height"] for p in obs[key]["measured"]] == \
            list(heights[:3] if key.endswith("low") else heights[3:]), obs[key]["measured"]
    # the Mi-Pro's own heights are not looked for on this impeller
    at_paper_heights = _by_id(paper_observations(*_build(), omega=OMEGA, bowl_radius=R, bed_height=0.03,
                                                 blade_top=0.010))
    assert at_paper_heights["fig11_rises_with_radius_low"]["status"] == TOO_FEW
