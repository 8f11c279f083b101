"""The impeller's torque and power draw over the analysis window, with honest error bars.

frames.h5 holds, per save, the loads the particles put on each mesh as the mean over the time steps
since the previous save (``mesh_torques`` (F, M, 3) N m about the mesh's rotation origin, and
``impeller_power`` (F,) W = -torque . omega).  The drive torque reported here is the torque the
motor applies about the impeller's axis to keep it turning, T = -torque . e with e the unit
vector of the impeller's angular velocity, so that T > 0 when the bed resists, and P = T |omega|.

Successive saves are correlated (a blade passes every 80 ms at 250 RPM; the bed's slow motions
last longer), so the standard error of the mean is s / sqrt(n_eff) with n_eff = n / tau_int and
tau_int the integrated autocorrelation time in samples, tau_int = 1 + 2 sum_{t=1}^{W} rho(t),
summed up to Sokal's automatic window: the smallest W with W >= 5 tau_int(W).  The estimate is
trustworthy when the window holds many autocorrelation times; ``reliable`` is False when
n < 50 tau_int (then the SEM is likely too small).  tau_int is never taken below 1: an
anti-correlated series is not credited with more than its n samples.
"""
from __future__ import annotations

import math

import numpy as np

from .io import AnalysisError

__all__ = ["mean_and_sem", "impeller_loads", "SOKAL_C"]

SOKAL_C = 5.0
RELIABLE_TAUS = 50.0


def _autocorrelation(x):
    """Normalised autocorrelation rho(t), t = 0..n-1, of a 1-D series (FFT, zero-padded)."""
    x = np.asarray(x, float) - np.mean(x)
    n = len(x)
    f = np.fft.rfft(x, n=2 * n)
    acf = np.fft.irfft(f * np.conj(f))[:n]
    return acf / acf[0] if acf[0] > 0 else np.zeros(n)


def mean_and_sem(x, dt=None):
    """Mean and standard error of the mean of a series of correlated samples.

    Parameters
    ----------
    x : array_like
        1-D samples (NaN samples are dropped), in any unit.
    dt : float, optional
        Time between samples (s), to state the correlation time in seconds.

    Returns
    -------
    dict
        mean and std (the unit of ``x``), sem (its standard error), n, tau_int (the integrated
        correlation time in samples; 1 for independent samples), tau_int_s (s, with ``dt``),
        n_effective = n / tau_int, reliable (n >= 50 tau_int) and method.
    """
    x = np.asarray(x, float)
    x = x[np.isfinite(x)]
    n = len(x)
    out = {"mean": math.nan, "sem": math.nan, "std": math.nan, "n": n, "tau_int": math.nan,
           "tau_int_s": math.nan, "n_effective": math.nan, "reliable": False,
           "method": "integrated autocorrelation time, Sokal's automatic window (c = 5)"}
    if n == 0:
        return out
    out["mean"] = float(x.mean())
    if n < 2:
        return out
    std = float(x.std(ddof=1))
    rho = _autocorrelation(x)
    tau = 1.0
    for w in range(1, n):
        tau = 1.0 + 2.0 * float(rho[1:w + 1].sum())
        if w >= SOKAL_C * tau:
            break
    # an anti-correlated series (tau < 1) would claim more than n independent samples: count n
    tau = max(tau, 1.0)
    n_eff = n / tau
    out.update(sem=std / math.sqrt(n_eff) if std > 0 else 0.0, std=std, tau_int=tau,
               n_effective=n_eff, reliable=bool(n >= RELIABLE_TAUS * tau))
    if dt is not None:
        out["tau_int_s"] = tau * float(dt)
    return out


def _read(run):
    import h5py
    with h5py.File(run.h5_path, "r") as f:
        if "mesh_torques" not in f or "impeller_power" not in f:
            return None
        n = run.n_frames
        return (np.asarray(f["mesh_torques"][:n], float), np.asarray(f["mesh_forces"][:n], float),
                np.asarray(f["impeller_power"][:n], float))


def impeller_loads(run, frames, omega):
    """The impeller's drive torque and power over a window of save points.

    A save's sample is the mean since the previous save, so only saves whose whole interval lies
    in the window are used.

    Parameters
    ----------
    run : Run
        The run (:func:`~openmmdem.analysis.io.load_run`).
    frames : range
        The save points of the window (:meth:`Run.window`).
    omega : (F,) array_like
        The impeller's signed angular speed (rad/s) at every save point of the run
        (:func:`~openmmdem.analysis.frames.impeller_motion`).

    Returns
    -------
    dict or None
        None when the run has no load datasets (a file of an older version); else torque_Nm (N m)
        and power_W (W) (:func:`mean_and_sem` each), window (s), mean_torque_vector_Nm,
        mean_force_on_impeller_N and the per-save ``series`` (time s, torque_Nm, power_W).
    """
    if run.impeller is None:
        raise AnalysisError("the run has no impeller")
    data = _read(run)
    if data is None:
        return None
    torques, forces, power = data
    i = run.impeller_index
    lo = max(frames.start + 1, 1)            # the first save's interval began before the window
    k = np.arange(lo, frames.stop)
    # the right-hand rule: omega_vec = omega * axis
    axis = run.impeller.axis / np.linalg.norm(run.impeller.axis)
    e = axis[None, :] * np.sign(omega[k])[:, None]
    drive = -np.einsum("ij,ij->i", torques[k, i], e)
    p = power[k]
    t = run.time[k]
    dt = float(np.median(np.diff(run.time))) if run.n_frames > 1 else None
    ok = np.isfinite(drive)
    return {
        "torque_Nm": mean_and_sem(drive, dt), "power_W": mean_and_sem(p, dt),
        "window": {"t_min": float(run.time[lo - 1]) if len(k) else math.nan,
                   "t_max": float(t[-1]) if len(k) else math.nan, "n_save_points": int(ok.sum())},
        "mean_torque_vector_Nm": np.nanmean(torques[k, i], axis=0).tolist() if ok.any() else None,
        "mean_force_on_impeller_N": np.nanmean(forces[k, i], axis=0).tolist() if ok.any() else None,
        "definitions": {"torque_Nm": "torque the drive applies about the impeller axis, -tau . e "
                                     "(tau: the particles' torque on the impeller about its origin, "
                                     "e: unit vector of its angular velocity); > 0 when the bed resists",
                        "power_W": "power the impeller delivers to the bed, -tau . omega",
                        "samples": "one per save: the mean over the steps since the previous save"},
        "series": {"time": t.tolist(), "torque_Nm": drive.tolist(), "power_W": p.tolist()},
    }
