"""The tables and plots of a sweep: ``sweep.csv``, ``sweep.json`` and one plot of each metric
against each varied parameter.

One row per run: ``run`` (its directory under ``runs/``), ``status`` ("complete", "unstable",
"bad parameters", "failed", "interrupted", "worker died", "not run"), the varied parameters (and
``seed`` with repeats), every metric with ``METRIC_sem`` beside those that have a standard
error, ``resumed_from_frame``, ``attempts``, ``threads``, ``error`` and ``notes`` (why a metric
is NaN).  NaN is ``nan`` in the CSV and ``null`` in the JSON.

The plots show each metric against each varied parameter, one line for each combination of the
other varied parameters; with repeats, a point is the mean over the repeats and its error bar
the standard error over them, otherwise the error bar is the run's own standard error (when
the metric has one).  Only complete runs are plotted.
"""
import csv
import json
import math
import os
from pathlib import Path

import numpy as np

__all__ = ["write_results", "plot_metric", "columns"]

_SUFFIX = ("resumed_from_frame", "attempts", "threads", "error", "notes", "run_dir")


def columns(rows, varied, metrics):
    """The CSV's columns in order.

    Parameters
    ----------
    rows : list of dict
        One per run.
    varied : list of str
        The varied parameters.
    metrics : list of Metric
        The metrics read.

    Returns
    -------
    list of str
        Column names.
    """
    metric_cols = []
    for m in metrics:
        metric_cols.append(m.column)
        if m.sem is not None:
            metric_cols.append(m.column + "_sem")
    return ["run", "status", *varied, *metric_cols, *_SUFFIX]


def _flat(row, varied):
    d = {"run": row["run"], "status": row["status"]}
    d.update({k: row["parameters"].get(k) for k in varied})
    d.update(row.get("values") or {})
    d.update({k: row.get(k) for k in _SUFFIX})
    d["notes"] = "; ".join(row.get("notes") or [])
    return d


def _json_value(x):
    if isinstance(x, float) and not math.isfinite(x):
        return None
    return x


def _atomic(path, text):
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(text)
    os.replace(tmp, path)


def write_results(out, rows, spec, runs, metrics, plots=True):
    """Write sweep.csv, sweep.json and (``plots``) plots/ into the sweep directory.

    The plots are only redrawn when sweep.json changes (a rerun that skipped every run is quick).

    Parameters
    ----------
    out : str or Path
        The sweep directory.
    rows : list of dict
        One per run.
    spec : SweepSpec
        The sweep.
    runs : list of PlannedRun
        The planned runs (their varied values).
    metrics : list of Metric
        The metrics read.
    plots : bool, optional
        Draw the plots.

    Returns
    -------
    dict
        name -> path of each file written.
    """
    out = Path(out)
    varied = list(runs[0].values) if runs else []
    cols = columns(rows, varied, metrics)
    flat = [_flat(r, varied) for r in rows]
    import io

    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=cols, extrasaction="ignore", lineterminator="\n")
    w.writeheader()
    for d in flat:
        w.writerow({k: ("" if d.get(k) is None else d.get(k)) for k in cols})
    _atomic(out / "sweep.csv", buf.getvalue())
    doc = {"base": spec.base, "options": spec.options, "varied": varied, "combine": spec.combine,
           "repeats": spec.repeats,
           "metrics": {m.column: {"file": m.file, "key": m.path, "sem_key": m.sem, "unit": m.unit,
                                  "timing": m.timing, "description": m.description} for m in metrics},
           "runs": [{k: _json_value(d.get(k)) for k in cols} for d in flat]}
    text = json.dumps(doc, indent=1, default=str)
    try:
        unchanged = (out / "sweep.json").read_text() == text
    except OSError:
        unchanged = False
    _atomic(out / "sweep.json", text)
    files = {"csv": out / "sweep.csv", "json": out / "sweep.json"}
    if not plots:
        return files
    for m in metrics:
        for p in varied:
            path = out / "plots" / f"{m.column}_vs_{p}.png"
            if not (unchanged and path.exists()):
                path = plot_metric(flat, m, p, [v for v in varied if v != p], path)
            if path is not None:
                files[f"{m.column}_vs_{p}"] = path
    return files


def _numeric(values):
    try:
        return [float(v) for v in values], True
    except (TypeError, ValueError):
        return list(range(len(values))), False


def plot_metric(flat, metric, param, others, path):
    """Plot a metric against a varied parameter (see the module's docstring).

    Parameters
    ----------
    flat : list of dict
        The rows, flattened (one value per column).
    metric : Metric
        What to plot (its unit labels the axis).
    param : str
        The parameter on the x axis.
    others : list of str
        The other varied parameters (one line per combination).
    path : str or Path
        The PNG to write.

    Returns
    -------
    str or Path or None
        ``path``, or None when no complete run has a finite value of the metric.
    """
    ok = [d for d in flat if d["status"] == "complete" and isinstance(d.get(metric.column), float)
          and math.isfinite(d[metric.column])]
    if not ok:
        return None
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    groups = {}
    for d in ok:
        groups.setdefault(tuple(d[o] for o in others), {}).setdefault(d[param], []).append(d)
    xs_all = sorted({d[param] for d in ok}, key=lambda v: (not isinstance(v, (int, float)), v))
    positions, numeric = _numeric(xs_all)
    where = dict(zip(xs_all, positions))
    fig, ax = plt.subplots(figsize=(5.5, 4))
    for key, by_x in sorted(groups.items(), key=lambda kv: str(kv[0])):
        xs, ys, es = [], [], []
        for x in sorted(by_x, key=lambda v: where[v]):
            ds = by_x[x]
            y = np.array([d[metric.column] for d in ds])
            if len(y) > 1:
                err = float(np.std(y, ddof=1) / np.sqrt(len(y)))
            else:
                err = ds[0].get(metric.column + "_sem")
                err = err if isinstance(err, float) and math.isfinite(err) else np.nan
            xs.append(where[x])
            ys.append(float(np.mean(y)))
            es.append(err)
        label = ", ".join(f"{o} = {v}" for o, v in zip(others, key)) or None
        ax.errorbar(xs, ys, yerr=np.nan_to_num(np.array(es, dtype=float)), marker="o", capsize=3, label=label)
    if not numeric:
        ax.set_xticks(positions, [str(x) for x in xs_all])
    unit = f" ({metric.unit})" if metric.unit else ""
    ax.set_xlabel(param)
    ax.set_ylabel(metric.column.replace("_", " ") + unit)
    ax.set_title(f"{metric.column} against {param}")
    if others:
        ax.legend(fontsize=7)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
