"""What a sweep runs: the spec (a TOML file, a dict, or command-line options), checked and
expanded into one :class:`PlannedRun` per run directory before any run starts.

A spec names a base command (``mipro`` or ``granulator``) whose options every run takes, as on
that command's own command line (option names without the leading ``--``), the options to vary
(each a list of values), how the lists combine (``grid``: every combination; ``zip``: the k-th
values together), how many repeats with different seeds, and the metrics to collect::

    base = "mipro"
    out = "runs/power_curve"
    repeats = 1
    combine = "grid"
    metrics = ["torque", "power", "near_wall_velocity"]

    [options]          # every run (the base command's options, its units: SI, RPM)
    preset = "quick"
    threads = 1

    [vary]
    rpm = [100, 250, 500, 1000]

Values are checked before any run starts: option names against the base command's parser,
numbers and units of the options the sweep knows (:data:`OPTION_KINDS`), then every run's
command line through the base command's own ``--dry-run`` (which resolves the preset and checks
that the particles fit), so a bad value is an error that names the run, not a failed run.
"""
import contextlib
import io
import itertools
import re
import tempfile
import tomllib
from dataclasses import dataclass, field
from pathlib import Path

from .. import units

__all__ = ["SpecError", "SweepSpec", "PlannedRun", "load_spec", "plan_runs", "option_text",
           "RUN_COMMANDS", "OPTION_KINDS", "MANAGED_OPTIONS"]

RUN_COMMANDS = ("mipro", "granulator")   # the commands that make one run directory
COMBINE = ("grid", "zip")
SPEC_KEYS = {"base", "out", "repeats", "combine", "metrics", "options", "vary", "scheduler",
             "workers", "timeout"}
# The sweep sets these for every run itself (the run directory, resume/overwrite, no per-run bar).
MANAGED_OPTIONS = {
    "out": "the sweep puts each run in its own directory under the sweep's out",
    "resume": "the sweep resumes unfinished runs itself",
    "overwrite": "the sweep decides when a run starts over (--retry-failed)",
    "dry-run": "the sweep checks every run with a dry run before it starts",
    "quiet": "the runs of a sweep never show their own progress bars",
    "help": "not a run option",
}
# Units and bounds of the options whose values the sweep checks itself (the base command checks
# the rest through its dry run).  kind: a units.quantity kind, or "count" / "threads".
OPTION_KINDS = {
    "particles": ("count", {"minimum": 1}),
    "rpm": ("rpm", {}),
    "duration": ("time", {"minimum": 0.0}),
    "save-every": ("time", {"positive": True}),
    "settle-max": ("time", {"minimum": 0.0}),
    "jog-angle": ("dimensionless", {"minimum": 0.0}),      # degrees, as on the command line
    "checkpoint-every": ("time", {"positive": True}),
    "seed": ("count", {"minimum": None}),
    "threads": ("threads", {}),
    "radius": ("length", {"positive": True}),
    "fill-height": ("length", {"positive": True}),
    "blades": ("count", {"minimum": 1}),
}


class SpecError(ValueError):
    """A sweep spec that cannot be run (raised before any run starts)."""


@dataclass
class SweepSpec:
    """A sweep, as given (see the module's docstring).

    Parameters
    ----------
    base : str
        The base command ("mipro" or "granulator").
    options : dict
        Options every run gets, by the base command's option names without ``--`` (a flag is
        ``True``); values in the command line's units (SI, RPM).
    vary : dict
        Option name -> list of values to sweep.
    combine : {"grid", "zip"}
        Every combination, or the k-th values together.
    repeats : int
        Runs of each combination, with different seeds.
    metrics : list of str or None
        The metrics to collect (None: the built-in ones).
    out : str or None
        The sweep directory.
    scheduler : str or None
        "tcp://HOST:PORT" of a running Dask scheduler (None: a LocalCluster).
    workers : int or None
        Worker processes of the LocalCluster.
    timeout : float
        Seconds to wait for the scheduler.
    """
    base: str = "mipro"
    options: dict = field(default_factory=dict)
    vary: dict = field(default_factory=dict)
    combine: str = "grid"
    repeats: int = 1
    metrics: list = None
    out: str = None
    scheduler: str = None
    workers: int = None
    timeout: float = 10.0


@dataclass
class PlannedRun:
    """One run of a sweep.

    Parameters
    ----------
    name : str
        Its directory under ``runs/``.
    values : dict
        The varied options and, with repeats, the seed.
    options : dict
        Every option it runs with.
    argv : list of str
        The base command's arguments, without ``--out`` (which the sweep adds per run) and without
        ``--threads`` unless the spec gives it.
    """
    name: str
    values: dict
    options: dict
    argv: list


def load_spec(source):
    """Read a sweep spec.

    Parameters
    ----------
    source : str, Path, dict or SweepSpec
        A TOML path, a dict with the spec's keys, or a SweepSpec.

    Returns
    -------
    SweepSpec
        The spec.

    Raises
    ------
    SpecError
        For an unreadable file or unknown keys.
    """
    if isinstance(source, SweepSpec):
        return source
    if isinstance(source, (str, Path)):
        path = Path(source)
        try:
            with open(path, "rb") as f:
                data = tomllib.load(f)
        except FileNotFoundError:
            raise SpecError(f"no sweep spec at {path}") from None
        except tomllib.TOMLDecodeError as exc:
            raise SpecError(f"{path} is not valid TOML: {exc}") from None
        return _from_dict(data, str(path))
    if isinstance(source, dict):
        return _from_dict(source, "the spec")
    raise SpecError(f"a sweep spec is a TOML path, a dict or a SweepSpec, got {type(source).__name__}")


def _from_dict(data, where):
    unknown = sorted(set(data) - SPEC_KEYS)
    if unknown:
        raise SpecError(f"{where}: unknown key(s) {', '.join(unknown)}; a spec has {', '.join(sorted(SPEC_KEYS))}")
    for key in ("options", "vary"):
        if not isinstance(data.get(key, {}), dict):
            raise SpecError(f"{where}: [{key}] must be a table of option = value")
    return SweepSpec(base=data.get("base", "mipro"), options=dict(data.get("options", {})),
                     vary=dict(data.get("vary", {})), combine=data.get("combine", "grid"),
                     repeats=data.get("repeats", 1), metrics=data.get("metrics"), out=data.get("out"),
                     scheduler=data.get("scheduler"), workers=data.get("workers"),
                     timeout=data.get("timeout", 10.0))


# ------------------------------------------------------------------------------ checks

def _base_parser(base):
    from ..cli import command_parser

    try:
        parser = command_parser(base)
    except KeyError:
        parser = None
    if base not in RUN_COMMANDS or parser is None:
        known = [c for c in RUN_COMMANDS if _has_command(c)]
        raise SpecError(f"unknown base command {base!r}; a sweep runs one of: {', '.join(known)}")
    return parser


def _has_command(name):
    from ..cli import command_parser

    try:
        command_parser(name)
        return True
    except KeyError:
        return False


def _actions(parser):
    """option name (without --) -> argparse action, for the long options of ``parser``."""
    return {s[2:]: a for s, a in parser._option_string_actions.items() if s.startswith("--")}


def _is_flag(action):
    return action.nargs == 0


def _check_name(name, actions, base):
    if name in MANAGED_OPTIONS:
        raise SpecError(f"--{name} cannot be set in a sweep: {MANAGED_OPTIONS[name]}")
    if name not in actions:
        close = [n for n in actions if n not in MANAGED_OPTIONS and (n.startswith(name[:3]) or name in n)]
        hint = f" (did you mean {', '.join('--' + c for c in close)}?)" if close else ""
        raise SpecError(f"unknown parameter {name!r}: openmmdem {base} has no option --{name}{hint}")


def _check_value(name, value, action):
    """The value as given, after the sweep's own type and unit checks (units.quantity)."""
    if _is_flag(action):
        if not isinstance(value, bool):
            raise SpecError(f"--{name} is a flag: give true or false, got {value!r}")
        return value
    if isinstance(value, (dict, type(None))):
        raise SpecError(f"--{name}: a value must be a number, a string or a list, got {value!r}")
    kind, bounds = OPTION_KINDS.get(name, (None, None))
    if kind is None:
        return value
    try:
        if kind == "count":
            return units.count(value, name, **bounds)
        if kind == "threads":
            return units.thread_count(value, name)
        return units.quantity(value, name, kind, **bounds)
    except (TypeError, ValueError) as exc:
        raise SpecError(f"--{name}: {exc}") from None


def option_text(value):
    """A value as the base command's command line takes it (lists comma-joined).

    Parameters
    ----------
    value : object
        A number, string, bool or list.

    Returns
    -------
    str
        The text (``2.0`` as ``2``).
    """
    if isinstance(value, (list, tuple)):
        return ",".join(option_text(v) for v in value)
    if isinstance(value, float):
        text = repr(value)
        return text[:-2] if text.endswith(".0") else text
    return str(value)


def _argv(options, actions):
    """The command line of ``options``, sorted by name: one spelling for one run, however the
    options were ordered (the sweep compares it with the one a run directory was made with)."""
    argv = []
    for name, value in sorted(options.items()):
        if _is_flag(actions[name]):
            if value:
                argv.append(f"--{name}")
        else:
            argv += [f"--{name}", option_text(value)]
    return argv


_UNSAFE = re.compile(r"[^A-Za-z0-9.+\-=]")


def _name_part(name, value):
    text = option_text(value)
    if "/" in text or "\\" in text:     # a file: its name without folders and suffix
        text = Path(text).stem
    return f"{name}={_UNSAFE.sub('-', text)}"


# ------------------------------------------------------------------------------ the plan

def plan_runs(spec, check_runs=True):
    """Check a spec and list its runs.

    Parameters
    ----------
    spec : SweepSpec
        The sweep.
    check_runs : bool, optional
        Also run the base command's dry run on every run.

    Returns
    -------
    list of PlannedRun
        The runs.

    Raises
    ------
    SpecError
        Naming the first problem: unknown keys or options, an empty or ragged list of values, values
        of the wrong type or unit, two runs with one name, and (with ``check_runs``) any run that the
        base command's dry run refuses.
    """
    spec = load_spec(spec)
    parser = _base_parser(spec.base)
    actions = _actions(parser)
    if spec.combine not in COMBINE:
        raise SpecError(f"combine must be one of {', '.join(COMBINE)}, got {spec.combine!r}")
    try:
        repeats = units.count(spec.repeats, "repeats", minimum=1)
    except (TypeError, ValueError) as exc:
        raise SpecError(str(exc)) from None
    options = {}
    for name, value in spec.options.items():
        _check_name(name, actions, spec.base)
        options[name] = _check_value(name, value, actions[name])
    vary = {}
    for name, values in spec.vary.items():
        _check_name(name, actions, spec.base)
        if not isinstance(values, (list, tuple)):
            values = [values]
        if len(values) == 0:
            raise SpecError(f"vary {name}: the list of values is empty (an empty grid has no runs)")
        checked = [_check_value(name, v, actions[name]) for v in values]
        texts = [option_text(v) for v in checked]
        if len(set(texts)) != len(texts):
            raise SpecError(f"vary {name}: a value is listed twice ({', '.join(texts)})")
        vary[name] = checked
    if "seed" in vary and repeats > 1:
        raise SpecError("vary seed and repeats > 1 both choose seeds: give one of them")
    if spec.combine == "zip" and len({len(v) for v in vary.values()}) > 1:
        raise SpecError("combine = zip needs lists of one length, got " +
                        ", ".join(f"{k}: {len(v)}" for k, v in vary.items()))
    names = list(vary)
    if not names:
        combos = [()]
    elif spec.combine == "grid":
        combos = list(itertools.product(*vary.values()))
    else:
        combos = list(zip(*vary.values()))
    seed0 = options.get("seed", 0)
    runs = []
    for combo in combos:
        for rep in range(repeats):
            values = dict(zip(names, combo))
            if repeats > 1:
                values["seed"] = seed0 + rep
            run_options = dict(options, **values)
            label = "_".join(_name_part(k, v) for k, v in values.items()) or "run"
            runs.append(PlannedRun(label, values, run_options, _argv(run_options, actions)))
    seen = {}
    for r in runs:
        if r.name in seen:
            raise SpecError(f"two runs would share the directory {r.name!r}: {seen[r.name]} and {r.values}")
        seen[r.name] = r.values
    if check_runs:
        for r in runs:
            dry_run_check(spec.base, r)
    return runs


def dry_run_check(base, run):
    """Run the base command's ``--dry-run`` on one run (in this process, into a temporary folder).

    Parameters
    ----------
    base : str
        The base command.
    run : PlannedRun
        The run.

    Returns
    -------
    dict or None
        Its resolved parameters (SI), or None when the dry run wrote none.

    Raises
    ------
    SpecError
        The dry run's one-line error.
    """
    import json

    from ..cli import main

    with tempfile.TemporaryDirectory(prefix="openmmdem-sweep-check-") as tmp:
        err = io.StringIO()
        with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(err):
            rc = main([base, *run.argv, "--dry-run", "--out", tmp])
        if rc != 0:
            lines = [ln for ln in err.getvalue().splitlines() if ln.strip()]
            why = lines[-1] if lines else f"exit status {rc}"
            raise SpecError(f"run {run.name}: {why}")
        try:
            return json.loads((Path(tmp) / "summary.json").read_text()).get("parameters")
        except (OSError, ValueError):
            return None
