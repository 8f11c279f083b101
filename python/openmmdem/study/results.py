"""The headline numbers a run's summary.json carries for scripts and sweeps: the impeller's torque
and power over the analysis window and the Lacey mixing index at the end of the main run.

They are computed from frames.h5 by :mod:`openmmdem.analysis` (the same window rule as the
analysis: from the paper's 5 s steady state, or the whole main run when it ends before), so
summary.json and analysis.json agree.
"""
import warnings

__all__ = ["run_results"]


def run_results(run_dir):
    """The impeller's loads and the mixing index of a finished run, for summary.json.

    Parameters
    ----------
    run_dir : str or Path
        The run directory.

    Returns
    -------
    dict
        ``{"impeller": {...}, "mixing": {...}}``: torque (N m) and power (W) with their standard
        errors, and the Lacey index over time (see docs/paper.md for the keys).
    """
    from ..analysis.frames import impeller_motion
    from ..analysis.io import load_run
    from ..analysis.loads import impeller_loads
    from ..analysis.mixing import DEFAULT_CELL_SIZE, DEFAULT_N_MIN, label_particles, lacey_index
    from ..analysis.report import STEADY_STATE_T_MIN, _json_safe

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")          # no velocities saved: only positions are needed
        run = load_run(run_dir)
    t_min = STEADY_STATE_T_MIN if run.time[-1] >= STEADY_STATE_T_MIN else float(run.time[0])
    frames = run.window(t_min, None)
    out = {}
    loads = impeller_loads(run, frames, impeller_motion(run).omega) if run.impeller is not None else None
    if loads is not None:
        out["impeller"] = {"torque_Nm": loads["torque_Nm"], "power_W": loads["power_W"],
                           "window": loads["window"], "definitions": loads["definitions"]}
    origin = run.impeller.origin if run.impeller is not None else (0.0, 0.0, 0.0)
    first = run.read_frames(0, 1).positions[0]
    last = run.read_frames(run.n_frames - 1, run.n_frames).positions[0]
    final = {s: lacey_index(last, label_particles(first, s, 0.0, origin), DEFAULT_CELL_SIZE,
                            DEFAULT_N_MIN, origin) for s in ("plane", "height")}
    out["mixing"] = {"lacey_final": final["plane"].M, "lacey_final_height": final["height"].M,
                     "random_sd": final["plane"].random_sd, "time_s": float(run.time[-1]),
                     "cell_size_m": DEFAULT_CELL_SIZE, "n_min": DEFAULT_N_MIN,
                     "split": "plane: the x > 0 side of the vertical plane x = 0 through the axis, "
                              "labelled at the start of the main run; height: above the median"}
    return _json_safe(out)
