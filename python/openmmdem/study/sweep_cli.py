"""``openmmdem sweep``: the command line of :func:`openmmdem.study.sweep.sweep`.

The sweep's own options are below; every other option is the base command's (``mipro`` by
default) and goes to every run, so ``openmmdem sweep --vary rpm=100,400 --particles 300
--duration 0.05 --out DIR`` is a complete sweep.  Options given here override the spec file's.
"""
import argparse
import sys

from ..cli import _Parser   # one-line errors, exit status 2

__all__ = ["main"]

_EPILOG = """\
A spec file (TOML) holds the same as the options:

  base = "mipro"                 # the command every run is
  out = "runs/power_curve"
  repeats = 1                    # runs of each combination, with seeds seed, seed+1, ...
  combine = "grid"               # grid: every combination; zip: the k-th values together
  metrics = ["torque", "power", "near_wall_velocity", "packing_density"]
  [options]                      # the base command's options, for every run
  preset = "quick"
  threads = 1
  [vary]
  rpm = [100, 250, 500, 1000]

Each run is an ordinary run directory DIR/runs/NAME (NAME from its values, e.g.
rpm=250_particles=2000).  Results: DIR/sweep.csv, DIR/sweep.json, DIR/plots/.  Run the same
command again to resume: ended runs are skipped, interrupted ones continue from their last
checkpoint.  Exit status: 0 every run complete, 1 some runs failed (see sweep.csv), 2 a bad
spec (nothing was run), 130 interrupted (some runs were; run it again to resume them).
"""


def _parser():
    p = _Parser(prog="openmmdem sweep", formatter_class=argparse.RawDescriptionHelpFormatter,
                description="A study of many runs on Dask: the base command (mipro) with some options "
                "varied, one run directory each, one table of results.", epilog=_EPILOG)
    p.add_argument("spec", nargs="?", metavar="SPEC.toml", help="the sweep's spec file (optional)")
    p.add_argument("--vary", action="append", default=[], metavar="NAME=V1,V2,...",
                   help="an option of the base command and its values (repeat for more)")
    p.add_argument("--combine", choices=("grid", "zip"), help="grid (default): every combination; "
                   "zip: the k-th values of every --vary together")
    p.add_argument("--repeats", type=int, metavar="N", help="runs of each combination, seeds SEED..SEED+N-1")
    p.add_argument("--base", metavar="COMMAND", help="the command each run is (default mipro)")
    p.add_argument("--metrics", metavar="M1,M2,...", help="the metrics to collect (default all; "
                   "see docs/sweeps.md), or FILE.json:key.path")
    p.add_argument("--out", metavar="DIR", help="the sweep directory (default: the spec's, else runs/sweep)")
    p.add_argument("--scheduler", metavar="tcp://HOST:PORT", help="an existing Dask scheduler "
                   "(default: a local cluster)")
    p.add_argument("--workers", type=int, metavar="N", help="local cluster: runs at once (default: "
                   "cores // threads per run)")
    p.add_argument("--timeout", type=float, metavar="S", help="seconds to wait for the scheduler (default 10)")
    p.add_argument("--retry-failed", action="store_true", help="start runs that ended unstable or failed over")
    p.add_argument("--progress", action=argparse.BooleanOptionalAction, default=None,
                   help="a bar over runs (default: on a terminal)")
    return p


def _auto(text):
    """A command-line value as int, float or str (the base command's parser checks it again)."""
    for kind in (int, float):
        try:
            return kind(text)
        except ValueError:
            pass
    return text


def _base_options(tokens, base):
    """The base command's options in ``tokens`` as a dict name -> value (True for a flag)."""
    from .sweep_spec import SpecError, _actions, _base_parser

    actions = _actions(_base_parser(base))
    options, i = {}, 0
    while i < len(tokens):
        tok = tokens[i]
        if not tok.startswith("--"):
            raise SpecError(f"unexpected argument {tok!r} (options of openmmdem {base} start with --)")
        name, eq, value = tok[2:].partition("=")
        action = actions.get(name)
        if action is not None and action.nargs == 0:
            options[name] = True
            i += 1
            continue
        if not eq:
            if i + 1 >= len(tokens):
                raise SpecError(f"--{name} needs a value")
            value = tokens[i + 1]
            i += 1
        options[name] = _auto(value)
        i += 1
    return options


def _vary(items):
    from .sweep_spec import SpecError

    out = {}
    for item in items:
        name, eq, values = item.partition("=")
        if not eq or not name:
            raise SpecError(f"--vary takes NAME=V1,V2,..., got {item!r}")
        out[name] = [_auto(v.strip()) for v in values.split(",") if v.strip()]
    return out


def _split(argv, parser, base_default="mipro"):
    """Split ``argv`` into the sweep's own arguments and the base command's options (argparse's
    parse_known_args would take the value of an unknown option for the positional SPEC)."""
    from .sweep_spec import _actions, _base_parser

    own = {s: a for s, a in parser._option_string_actions.items()}
    mine, base_tokens, i = [], [], 0
    base = base_default
    if "--base" in argv[:-1]:
        base = argv[argv.index("--base") + 1]
    base_actions = None
    while i < len(argv):
        tok = argv[i]
        key = tok.split("=", 1)[0]
        if key in own or not tok.startswith("--"):
            takes = key in own and own[key].nargs != 0 and "=" not in tok
            mine += argv[i:i + 1 + takes]
            i += 1 + takes
            continue
        if base_actions is None:
            base_actions = _actions(_base_parser(base))
        action = base_actions.get(key[2:])
        takes = "=" not in tok and not (action is not None and action.nargs == 0)
        base_tokens += argv[i:i + 1 + takes]
        i += 1 + takes
    return mine, base_tokens


def main(argv=None):
    """Run ``openmmdem sweep``.

    Parameters
    ----------
    argv : list of str, optional
        The arguments after ``sweep`` (default ``sys.argv[1:]``).

    Returns
    -------
    int
        The exit status: 0 every run complete, 1 some run unstable or failed, 2 bad input, 130
        interrupted.
    """
    from .sweep_spec import SpecError, load_spec

    argv = list(sys.argv[1:] if argv is None else argv)
    parser = _parser()
    try:
        mine, rest = _split(argv, parser)
        try:
            args = parser.parse_args(mine)
        except SystemExit as exc:
            return exc.code if isinstance(exc.code, int) else 2
        spec = load_spec(args.spec) if args.spec else load_spec({})
        if args.base:
            spec.base = args.base
        spec.options.update(_base_options(rest, spec.base))
        spec.vary.update(_vary(args.vary))
        for key in ("combine", "repeats", "out", "scheduler", "workers", "timeout"):
            if getattr(args, key) is not None:
                setattr(spec, key, getattr(args, key))
        if args.metrics:
            spec.metrics = [m.strip() for m in args.metrics.split(",") if m.strip()]
        from .sweep import SweepInterrupted, sweep

        result = sweep(spec, retry_failed=args.retry_failed, progress=args.progress)
    except SpecError as exc:
        print(f"openmmdem sweep: error: {exc}", file=sys.stderr)
        return 2
    except SweepInterrupted as exc:
        print(f"openmmdem sweep: interrupted; the tables in {exc.result.out} hold the runs that ended; "
              "run the same command again to resume", file=sys.stderr)
        return 130
    except KeyboardInterrupt:   # before any run started (e.g. while the cluster started)
        print("openmmdem sweep: interrupted; run the same command again to resume", file=sys.stderr)
        return 130
    counts = {}
    for r in result.rows:
        counts[r["status"]] = counts.get(r["status"], 0) + 1
    print(f"sweep of {len(result.rows)} runs in {result.out}: " +
          ", ".join(f"{n} {s}" for s, n in sorted(counts.items())) +
          (f" ({len(result.rows) - len(result.launched)} skipped)" if len(result.launched) < len(result.rows) else ""))
    for r in result.rows:
        if r["status"] != "complete":
            print(f"  {r['run']}: {r['status']}: {r['error']}")
    print(f"  {result.files['csv']}\n  {result.files['json']}")
    if any(r["status"] == "interrupted" for r in result.rows):
        return 130
    return 0 if result.complete else 1
