"""The numbers a sweep collects from each run directory, read by documented key paths.

Each metric is a key path into one of the run's JSON files (``summary.json``, written by the
run; ``analysis.json``, written by its analysis), with the path of its standard error where
there is one.  A key that is absent (a run made before the key existed, a run without its
analysis, a quantity with no samples) gives NaN and a note in the row, never an error.

A spec may also name any other number as ``"FILE:dotted.key.path"`` (e.g.
``"analysis.json:impeller.rpm_mean"``); its column is named after the path.
"""
import json
import math
from dataclasses import dataclass
from pathlib import Path

__all__ = ["Metric", "METRICS", "DEFAULT_METRICS", "resolve_metrics", "read_metrics", "lookup"]


@dataclass(frozen=True)
class Metric:
    """One number a sweep reads from each run.

    Parameters
    ----------
    column : str
        Its name in sweep.csv.
    file : str
        The run's file that holds it (e.g. "summary.json").
    path : str
        Its dotted path in that file.
    unit : str
        Its SI unit.
    sem : str, optional
        The path of its standard error of the mean (None: none).
    timing : bool, optional
        A speed or time, which differs between machines (excluded when runs are compared).
    description : str, optional
        What it is, for ``--help``.
    fallback : (str, str), optional
        (file, path) read when ``path`` is absent (the same number, written in two places).
    """
    column: str
    file: str
    path: str
    unit: str
    sem: str = None
    timing: bool = False
    description: str = ""
    fallback: tuple = None


METRICS = {m.column: m for m in (
    Metric("near_wall_velocity", "analysis.json", "near_wall_tangential_velocity", "m/s",
           description="mean tangential velocity in the camera cell at the wall (Fig. 7)"),
    Metric("torque", "summary.json", "impeller.torque_Nm.mean", "N m", sem="impeller.torque_Nm.sem",
           description="torque the drive applies to the impeller, about its axis, over the analysis window"),
    Metric("power", "summary.json", "impeller.power_W.mean", "W", sem="impeller.power_W.sem",
           description="impeller power draw over the analysis window"),
    Metric("packing_density", "analysis.json", "mean_packing_density", "1",
           description="mean packing density of the horizontal sections (Eq. 18)"),
    Metric("lacey_final", "summary.json", "mixing.lacey_final", "1",
           fallback=("analysis.json", "mixing_index.plane.final"),
           description="Lacey mixing index at the last save point (halves split by a vertical plane "
                       "through the axis)"),
    Metric("max_overlap", "summary.json", "max_overlap_fraction", "fraction of d",
           description="largest overlap at the saved frames, as a fraction of the diameter"),
    Metric("mean_overlap", "summary.json", "mean_overlap_fraction", "fraction of d",
           description="mean overlap of touching pairs at the saved frames"),
    Metric("wall_time", "summary.json", "wall_time_s", "s", timing=True,
           description="wall-clock time of the run (the last attempt, when resumed)"),
    Metric("particle_steps_per_second", "summary.json", "particle_steps_per_second", "1/s",
           timing=True, description="particles x steps per second of stepping"),
)}
DEFAULT_METRICS = tuple(METRICS)


def resolve_metrics(names):
    """The metrics of a list of names.

    Parameters
    ----------
    names : list of str or None
        Keys of :data:`METRICS` or ``"FILE:dotted.path"``; None: every built-in one.

    Returns
    -------
    list of Metric
        In the order given.

    Raises
    ------
    ValueError
        For an unknown name.
    """
    if names is None:
        return [METRICS[n] for n in DEFAULT_METRICS]
    if isinstance(names, str) or not all(isinstance(n, str) for n in names):
        raise ValueError(f"metrics must be a list of names, got {names!r}")
    out = []
    for n in names:
        if n in METRICS:
            out.append(METRICS[n])
        elif ":" in n and n.split(":", 1)[0].endswith(".json") and n.split(":", 1)[1]:
            file, path = n.split(":", 1)
            out.append(Metric(path, file, path, ""))
        else:
            raise ValueError(f"unknown metric {n!r}; known: {', '.join(METRICS)}, or FILE.json:key.path")
    if len({m.column for m in out}) != len(out):
        raise ValueError(f"a metric is listed twice: {names}")
    return out


def lookup(data, path):
    """``data[a][b]...`` for a dotted path "a.b...".

    Parameters
    ----------
    data : dict
        Nested dicts (a JSON file's content).
    path : str
        The dotted path.

    Returns
    -------
    object
        The value there.

    Raises
    ------
    KeyError
        Naming the missing part.
    """
    node = data
    for i, part in enumerate(path.split(".")):
        if not isinstance(node, dict) or part not in node:
            raise KeyError(".".join(path.split(".")[:i + 1]))
        node = node[part]
    return node


def _has(data, path):
    try:
        lookup(data, path)
        return True
    except KeyError:
        return False


def _number(value):
    if value is None:
        return math.nan
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise TypeError(type(value).__name__)
    return float(value)


def _load(run_dir, name, cache):
    if name not in cache:
        try:
            with open(Path(run_dir) / name) as f:
                cache[name] = json.load(f)
        except (OSError, ValueError):
            cache[name] = None
    return cache[name]


def read_metrics(run_dir, metrics):
    """Read the metrics of one run.

    Parameters
    ----------
    run_dir : str or Path
        The run directory.
    metrics : list of Metric
        What to read.

    Returns
    -------
    values : dict
        column -> float in the metric's unit (NaN where absent), with ``column_sem`` beside a metric
        that has one.
    notes : list of str
        What was absent and why.
    """
    cache, values, notes = {}, {}, []
    for m in metrics:
        if m.fallback is not None and not _has(_load(run_dir, m.file, cache), m.path) \
                and _has(_load(run_dir, m.fallback[0], cache), m.fallback[1]):
            m = Metric(m.column, *m.fallback, m.unit)
        data = _load(run_dir, m.file, cache)
        for column, path in ((m.column, m.path), (m.column + "_sem", m.sem)):
            if path is None:
                continue
            if data is None:
                values[column] = math.nan
                if column == m.column:
                    notes.append(f"{m.column}: no readable {m.file}")
                continue
            try:
                values[column] = _number(lookup(data, path))
                if math.isnan(values[column]) and column == m.column:
                    notes.append(f"{m.column}: {m.file} {path} is null (no samples)")
            except KeyError as exc:
                values[column] = math.nan
                notes.append(f"{column}: {m.file} has no {exc.args[0]}")
            except TypeError as exc:
                values[column] = math.nan
                notes.append(f"{column}: {m.file} {path} is not a number ({exc})")
    return values, notes
