"""Lacey mixing index on synthetic beds: segregated -> 0, random -> 1 within sampling error."""
import math
import os
import sys

import numpy as np
import pytest

sys.path.insert(0, os.path.dirname(__file__))
import synthetic_run as syn  # noqa: E402

from openmmdem.analysis import AnalysisError, load_run  # noqa: E402
from openmmdem.analysis.mixing import label_particles, lacey_index, mixing_over_time  # noqa: E402


def _bed(n, seed=0, height=0.03):
    rng = np.random.default_rng(seed)
    return syn._uniform_in_cylinder(rng, n, syn.R_BOWL, height)


def test_segregated_halves_give_zero():
    # an 18 mm bed: its median height (9 mm) and the plane x = 0 are both cell boundaries of
    # the 9 mm cells, so every cell is pure
    pos = _bed(20000, height=0.018)
    for split in ("plane", "height"):
        lab = label_particles(pos, split)
        assert 0.45 < lab.mean() < 0.55
        m = lacey_index(pos, lab)
        assert abs(m.M) < 0.02, (split, m)
        assert m.n_cells > 20 and m.n_bar > 10
    # with cells that the median height cuts, those cells hold both kinds: M is above 0 by
    # about the fraction of particles in them (a third of a 30 mm bed's 9 mm layers)
    pos = _bed(20000, height=0.03)
    assert 0.15 < lacey_index(pos, label_particles(pos, "height")).M < 0.4


def test_random_labels_give_one_within_sampling_error():
    pos = _bed(20000, seed=1)
    rng = np.random.default_rng(2)
    values = []
    for k in range(20):
        lab = rng.random(len(pos)) < 0.3
        m = lacey_index(pos, lab)
        assert abs(m.M - 1.0) < 4.0 * m.random_sd, m
        values.append(m.M)
    # the 20 draws scatter about 1 as the chi^2 argument says
    sd = m.random_sd
    assert abs(np.mean(values) - 1.0) < 4.0 * sd / math.sqrt(len(values))
    assert 0.5 * sd < np.std(values) < 1.6 * sd


def test_mixing_is_between_and_orders_partial_states():
    pos = _bed(20000, seed=3)
    lab = label_particles(pos, "plane")
    rng = np.random.default_rng(4)
    ms = []
    for frac in (0.0, 0.3, 0.7, 1.0):
        mixed = lab.copy()
        pick = rng.random(len(lab)) < frac     # these get a fresh random label
        mixed[pick] = rng.random(pick.sum()) < 0.5
        ms.append(lacey_index(pos, mixed).M)
    assert all(a < b for a, b in zip(ms, ms[1:])), ms
    # a fraction f re-labelled at random leaves a variance (1 - f)^2 of the segregated one
    assert ms[1] == pytest.approx(1 - 0.7 ** 2, abs=0.05)


def test_cells_below_n_min_are_not_counted_and_bad_input():
    pos = _bed(200)
    m = lacey_index(pos, pos[:, 0] > 0, cell_size=1e-3)    # 1 mm cells hold at most one centre
    assert m.n_cells == 0 and math.isnan(m.M)
    with pytest.raises(AnalysisError, match="same label"):
        lacey_index(pos, np.ones(len(pos), bool))
    with pytest.raises(AnalysisError, match="split"):
        label_particles(pos, "diagonal")
    with pytest.raises(AnalysisError, match="do not match"):
        lacey_index(pos, np.ones(3, bool))


def test_over_time_of_a_run_labels_at_the_first_save(tmp_path):
    # solid-body rotation keeps every particle's neighbours, so it mixes nothing: the height
    # split stays as it was; the plane split turns with the bed, and only the cells the turned
    # plane now cuts hold both kinds
    syn.write_run(tmp_path, "solid_body", n_particles=3000, n_frames=40, dt=5e-3)
    res = mixing_over_time(load_run(tmp_path), max_points=10)
    assert len(res["time"]) == 10 and res["time"][0] == 0.0
    h = np.array(res["height"]["M"])
    assert np.nanmax(np.abs(h - h[0])) < 0.05
    plane = np.array(res["plane"]["M"])
    assert abs(plane[0]) < 0.02 and np.nanmax(plane) < 0.3
    assert res["plane"]["final"] == plane[-1] and res["cell_size"] == 9e-3
