"""The ``openmmdem`` command: the Mi-Pro study, the paper's validation runs, the analysis.

    openmmdem mipro [--preset quick|paper] [--particles N] [--rpm R] [--duration S] ...
    openmmdem granulator --bowl BOWL --impeller IMPELLER [--units mm] [--axis X,Y,Z] ... (the same)
    openmmdem drop [--out DIR]
    openmmdem timestep-study [--out DIR]
    openmmdem analyze RUN_DIR [...]
    openmmdem sweep [SPEC.toml] [--vary NAME=V1,V2 ...] [mipro options] [--out DIR]
    openmmdem paraview RUN_DIR
    openmmdem movie RUN_DIR [--every K] [--out FILE]

Exit status: 0 done, 2 bad arguments (one line on stderr, no traceback), 3 the run became
unstable (files flushed, summary.json says so), 130 interrupted by Ctrl-C and 143 by SIGTERM
(files flushed, resume with --resume).
"""
import argparse
import datetime
import math
import os
import re
import shlex
import sys
import warnings
from pathlib import Path

__all__ = ["main"]

from .platforms import ALL_KERNEL_PLATFORMS, KERNEL_PLATFORMS

# The platforms this build has DemForce/DemIntegrator kernels for (importing the package loaded them),
# in the order --help lists them.
SUPPORTED_PLATFORMS = tuple(p for p in ALL_KERNEL_PLATFORMS if p in KERNEL_PLATFORMS)

_EPILOG_MIPRO = """\
presets (every entry of the paper's Table 2 is the same in both, except the number of particles):
  paper  Table 2 and section 3.5 exactly: 18,000 particles of r = 1 mm, rho = 1750 kg/m^3,
         e = 0.9, mu = 0.3 (particle-particle and particle-geometry), k = 1e4 N/m,
         dt = 5.41e-6 s, 250 RPM; settle, jog +-360 deg at 60 RPM, 10 s main run, a save every
         1 ms.  About 3.3e10 particle-steps: about an hour on two cores (CPU platform).
  quick  (default) about 2 minutes on two cores (CPU platform).  It trades away:
{quick}

A run directory holds trajectory.dcd (OpenMM DCDReporter) with topology.cif (load both with
mdtraj.load("trajectory.dcd", top="topology.cif"): nm), frames.h5 (SI, every save), summary.json,
and checkpoint files.  Exit status: 0 ok, 2 bad arguments, 3 unstable run, 130 interrupted
(Ctrl-C), 143 terminated (SIGTERM, e.g. a batch job's time limit); both resume with --resume.
"""


class _Parser(argparse.ArgumentParser):
    """argparse with a one-line error (no usage dump) and exit status 2.

    A value such as ``-1e-11`` is read as a (negative) number, so that the option's own check
    names it, rather than as an unknown option (argparse alone knows only ``-1`` and ``-1.5``).
    """

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        self._negative_number_matcher = re.compile(r"^-(\d+\.?\d*|\.\d+)([eE][-+]?\d+)?$")

    def error(self, message):
        self.exit(2, f"{self.prog}: error: {message}\n")


class _BadArguments(Exception):
    pass


def _positive(kind):
    def parse(text):
        try:
            v = kind(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
        if not (v > 0 and math.isfinite(v)):
            raise argparse.ArgumentTypeError(f"must be positive, got {text}")
        return v
    return parse


def _non_negative(text):
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
    if not v >= 0:
        raise argparse.ArgumentTypeError(f"must not be negative, got {text}")
    return v


def _floats(text):
    try:
        return [float(x) for x in text.split(",") if x.strip()]
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a comma-separated list of numbers: {text!r}") from None


def _parser():
    from .study.presets import QUICK

    p = _Parser(prog="openmmdem", description="DEM of granular flow on OpenMM: the Mi-Pro study of "
                "Watson et al., its validation runs and its analysis (SI units throughout).")
    sub = p.add_subparsers(dest="command", metavar="COMMAND")
    sub.required = True

    m = sub.add_parser("mipro", help="the Mi-Pro granulator run of section 3.5 (settle, jog, main run)",
                       description="Fill the Mi-Pro bowl, settle, jog the impeller, run at the chosen "
                       "speed saving frames, then analyse the run (when openmmdem.analysis is there).",
                       epilog=_EPILOG_MIPRO.format(quick="\n".join(f"         - {t}" for t in QUICK.trades_away)),
                       formatter_class=argparse.RawDescriptionHelpFormatter)
    m.add_argument("--preset", default="quick", metavar="quick|paper",
                   help="parameter set (default quick; see below)")
    m.add_argument("--particles", type=_positive(int), metavar="N",
                   help="number of particles (paper: 18000; quick: %d)" % QUICK.n_particles)
    m.add_argument("--rpm", type=float, metavar="R", help="impeller speed of the main run in revolutions "
                   "per minute (default 250, Table 2; positive is the paper's sense, clockwise seen from "
                   "above; negative turns backwards)")
    m.add_argument("--duration", type=_non_negative, metavar="S",
                   help="main-run length in seconds of simulated time (paper 10, quick %g)" % QUICK.duration)
    m.add_argument("--save-every", type=_positive(float), metavar="S",
                   help="seconds of simulated time between saved frames, rounded to whole time steps "
                   "(paper 0.001, quick %g)" % QUICK.save_every)
    m.add_argument("--platform", default="CPU", metavar="|".join(SUPPORTED_PLATFORMS),
                   help="OpenMM platform (default CPU, the fast one; Reference runs the same engine on one thread)")
    m.add_argument("--threads", type=_positive(int), metavar="T",
                   help="CPU threads (CPU platform only; default all cores)")
    m.add_argument("--out", metavar="DIR", help="run directory (default runs/mipro-PRESET-DATE-TIME)")
    m.add_argument("--resume", action="store_true",
                   help="continue the run in --out DIR from its last checkpoint (same parameters; "
                   "--duration may be longer)")
    m.add_argument("--dry-run", action="store_true",
                   help="write DIR/summary.json with the resolved parameters (SI) and exit")
    m.add_argument("--seed", type=int, metavar="SEED", help="seed of the fill's random jitter (default 0)")
    m.add_argument("--settle-max", type=_non_negative, metavar="S",
                   help="time limit of the settle in s (paper 2, quick %g; short settles warn)" % QUICK.settle_max)
    m.add_argument("--jog-angle", type=_non_negative, metavar="DEG",
                   help="jog angle each way in degrees (paper 360, quick %g; 0: no jog)" % QUICK.jog_angle_deg)
    m.add_argument("--checkpoint-every", type=_positive(float), default=0.1, metavar="S",
                   help="seconds of simulated main run between checkpoints (default 0.1)")
    m.add_argument("--normal-force", choices=("native", "custom"), default=None,
                   help="who computes the elastic normal spring: native (default, DemForce, fast) or "
                   "custom (an editable CustomNonbondedForce, same law, 3-4.5x slower on the CPU platform)")
    m.add_argument("--save-fields", default=None, metavar="F1,F2,...",
                   help="per-particle datasets of frames.h5: positions (always kept), velocities, "
                   "angular_velocities, forces (default all)")
    m.add_argument("--float32", action="store_true",
                   help="store frames.h5's per-particle datasets in single precision (half the disk)")
    m.add_argument("--bridge-volume", type=_non_negative, metavar="V",
                   help="a wet bed: liquid volume of each bridge between granules and with the walls, in m^3 "
                        "(default 0, dry, as the paper's)")
    m.add_argument("--surface-tension", type=_positive(float), metavar="G",
                   help="surface tension of the binder in N/m (default 0.072, water)")
    m.add_argument("--contact-angle", type=_non_negative, metavar="DEG",
                   help="contact angle of the binder on the granules in degrees, below 90 (default 0, water)")
    m.add_argument("--liquid-viscosity", type=_non_negative, metavar="PA_S",
                   help="dynamic viscosity of the binder in Pa s for the bridges' viscous force (default 0: none)")
    m.add_argument("--no-analysis", action="store_true", help="skip the analysis after the run")
    m.add_argument("--overwrite", action="store_true", help="allow a new run in a DIR that holds one")
    m.add_argument("--quiet", action="store_true", help="no progress bar (it only shows on a terminal anyway)")

    from .study.granulator import add_granulator_parser
    add_granulator_parser(sub, m)

    d = sub.add_parser("drop", help="the drop test of Fig. 4: restitution against damping (Table 1)",
                       description="A 1 mm sphere (641 kg/m^3, k = 1e4 N/m, dt = 3.42e-6 s) dropped from "
                       "0.03 m onto a floor for each e; writes drop.png, drop.csv, drop.json.")
    d.add_argument("--out", default="runs/validation", metavar="DIR", help="output folder (default runs/validation)")
    d.add_argument("--restitution", type=_floats, metavar="E1,E2,...",
                   help="requested restitution coefficients (default 0.1,0.2,...,1.0)")
    d.add_argument("--timestep", type=_positive(float), metavar="S", help="time step in s (default 3.42e-6, Table 1)")
    d.add_argument("--height", type=_positive(float), metavar="M", help="drop height in m (default 0.03)")
    d.add_argument("--platform", default="Reference", metavar="|".join(SUPPORTED_PLATFORMS), help="OpenMM platform (default Reference)")

    t = sub.add_parser("timestep-study", help="the time-step study of Fig. 5: energy error against C",
                       description="An undamped 1 mm sphere dropped from 0.042 m for each C of Eq. 14 "
                       "(dt = C sqrt(m/k)); writes timestep_study.png, .csv, .json.")
    t.add_argument("--out", default="runs/validation", metavar="DIR", help="output folder (default runs/validation)")
    t.add_argument("--C", dest="Cs", type=_floats, metavar="C1,C2,...",
                   help="values of C (default 0.02,0.05,0.1,0.15,0.2,0.3,0.4,0.5,0.6,0.8,1.0)")
    t.add_argument("--height", type=_positive(float), metavar="M", help="drop height in m (default 0.042)")
    t.add_argument("--platform", default="Reference", metavar="|".join(SUPPORTED_PLATFORMS), help="OpenMM platform (default Reference)")

    sub.add_parser("analyze", help="analyse a run directory (openmmdem analyze RUN_DIR --help)",
                   add_help=False)
    sub.add_parser("sweep", help="a study of many runs on Dask (openmmdem sweep --help)", add_help=False)
    sub.add_parser("paraview", help="write RUN_DIR/frames.xdmf for ParaView (every run writes it; "
                   "this is for runs made before)", add_help=False)
    sub.add_parser("movie", help="animate a run: side and top views coloured by speed "
                   "(openmmdem movie RUN_DIR --help)", add_help=False)
    return p


def command_parser(name):
    """The argparse parser of one subcommand (a sweep reads its base command's options).

    Parameters
    ----------
    name : str
        The subcommand ("mipro", "granulator", "drop", ...).

    Returns
    -------
    argparse.ArgumentParser
        Its parser.
    """
    for action in _parser()._subparsers._group_actions:
        if isinstance(action, argparse._SubParsersAction) and name in action.choices:
            return action.choices[name]
    raise KeyError(name)


def _platforms():
    import openmm

    return [openmm.Platform.getPlatform(i).getName() for i in range(openmm.Platform.getNumPlatforms())]


def _check_platform(name, threads=None):
    from .units import thread_count

    if name not in _platforms():
        raise _BadArguments(f"unknown OpenMM platform {name!r}; openmmdem runs on {' and '.join(SUPPORTED_PLATFORMS)}")
    from .simulation import SUPPORTED_PLATFORMS as built

    if name not in built:
        raise _BadArguments(f"openmmdem has kernels for the {' and '.join(built)} platforms only, not {name}")
    if threads is not None and name != "CPU":
        raise _BadArguments("--threads applies to the CPU platform only")
    if threads is not None:
        try:
            thread_count(threads, "--threads")
        except ValueError as exc:
            raise _BadArguments(str(exc)) from None


def _check_out(out):
    """--out must be a directory this process can write into, or one it can create (checked
    before a run, without creating anything)."""
    out = Path(out)
    if out.exists():
        if not out.is_dir():
            raise _BadArguments(f"--out {out} is a file, not a directory")
        if not os.access(out, os.W_OK | os.X_OK):
            raise _BadArguments(f"--out {out} is not writable")
        return
    parent = out.absolute().parent
    while not parent.exists():
        parent = parent.parent
    if not parent.is_dir():
        raise _BadArguments(f"--out {out} cannot be created: {parent} is a file")
    if not os.access(parent, os.W_OK | os.X_OK):
        raise _BadArguments(f"--out {out} cannot be created: {parent} is not writable")


def _resume_command(a, out):
    """The command line that continues this run: the same options, --resume, --out."""
    argv = [x for x in getattr(a, "argv", ["mipro"]) if x not in ("--resume", "--overwrite")]
    if a.out is None:
        argv += ["--out", str(out)]
    return shlex.join(["openmmdem", *argv, "--resume"])


# ------------------------------------------------------------------------------ mipro

def _mipro(a):
    """``openmmdem mipro`` and ``openmmdem granulator`` (its geometry from files)."""
    from .study import granulator
    from .study.fill import FillError
    from .study.guards import InstabilityError
    from .study.presets import preset
    from .study.procedure import RunOptions, dry_run, run_mipro
    from .study.checkpoint import ResumeError

    try:
        params = preset(a.preset, n_particles=a.particles, rpm=a.rpm, duration=a.duration,
                        save_every=a.save_every, seed=a.seed, normal_force=a.normal_force,
                        settle_max=a.settle_max, jog_angle_deg=a.jog_angle, bridge_volume=a.bridge_volume,
                        surface_tension=a.surface_tension, contact_angle_deg=a.contact_angle,
                        liquid_viscosity=a.liquid_viscosity)
        if a.bridge_volume is None and any(x is not None for x in (a.surface_tension, a.contact_angle, a.liquid_viscosity)):
            raise ValueError("--surface-tension, --contact-angle and --liquid-viscosity describe the liquid bridges of "
                             "a wet bed: give its --bridge-volume too")
        if a.command == "granulator":
            params, geometry = granulator.geometry_from_args(a, params)
        else:
            geometry = granulator.mipro_geometry(params)
            granulator.fill_positions(params, geometry)
    except (ValueError, FillError) as exc:
        raise _BadArguments(str(exc)) from None
    if a.command == "granulator":     # the mesh test's report and what was measured, first
        for line in geometry.describe():
            print(f"openmmdem granulator: {line}")
    for w in geometry.warnings:
        print(f"openmmdem {a.command}: warning: {w}", file=sys.stderr)
    _check_platform(a.platform, a.threads)
    if a.platform in ("OpenCL", "CUDA") and params.normal_force == "custom":
        raise _BadArguments("--normal-force custom adds a CustomNonbondedForce beside the DemForce, which the GPU "
                            "kernels do not run; use --normal-force native there")
    if a.resume and not a.out:
        raise _BadArguments("--resume needs --out DIR (the run directory to continue)")
    stamp = datetime.datetime.now().strftime("%Y%m%d-%H%M%S")
    out = Path(a.out or f"runs/{a.command}-{params.name}-{stamp}")
    options = RunOptions(platform=a.platform, threads=a.threads, checkpoint_every=a.checkpoint_every,
                         progress=False if a.quiet else None, **_output_options(a))
    _check_out(out)
    disk = _disk_check(params, options, out, a)
    if a.dry_run:
        if (out / "frames.h5").exists() and not a.overwrite:
            raise _BadArguments(f"{out} already holds a run; a dry run would overwrite its summary.json")
        dry_run(params, out, options, geometry)
        print(disk)
        print(f"resolved parameters written to {out / 'summary.json'}")
        return 0
    print(f"openmmdem {a.command}: preset {params.name}, {params.n_particles} particles, {params.rpm:g} RPM for "
          f"{params.duration:g} s, dt = {params.timestep:.3g} s, on {a.platform}; run directory {out}")
    if params.trades_away:
        print("against the paper's run this trades away: " + "; ".join(params.trades_away))
    print(disk)
    resume_command = _resume_command(a, out)
    try:
        summary = run_mipro(params, out, options, resume=a.resume, overwrite=a.overwrite, geometry=geometry,
                            resume_command=resume_command)
    except ResumeError as exc:
        raise _BadArguments(str(exc)) from None
    except InstabilityError as exc:
        print(f"openmmdem {a.command}: {exc}", file=sys.stderr)
        print(f"openmmdem {a.command}: the files in {out} hold every frame saved before it", file=sys.stderr)
        return 3
    except KeyboardInterrupt as exc:   # Ctrl-C, or SIGTERM (a scheduler's end of job)
        from .study.signals import EXIT_INTERRUPTED, EXIT_TERMINATED, Terminated

        what = "terminated (SIGTERM)" if isinstance(exc, Terminated) else "interrupted"
        print(f"\nopenmmdem {a.command}: {what}; the files in {out} hold every saved frame; continue with: "
              f"{resume_command}", file=sys.stderr)
        return EXIT_TERMINATED if isinstance(exc, Terminated) else EXIT_INTERRUPTED
    speed = summary.get("particle_steps_per_second")
    print(f"done in {summary['wall_time_s']:.1f} s wall ("
          f"{f'{speed:.3g}' if speed else 'n/a'} particle-steps/s); max overlap {100 * summary['max_overlap_fraction']:.3g}% of d, mean "
          f"{100 * summary['mean_overlap_fraction']:.3g}%; {summary['particles_outside_bowl']} particles "
          "outside the bowl" + (f", {summary['particles_left_through_open_top']} left through its open top"
                                if geometry.cavity.open_top else ""))
    _print_results(summary)
    for key in ("trajectory", "topology", "frames", "summary"):
        print(f"  {key:10s} {summary['files'][key]}")
    if not a.no_analysis:
        _analyse(out)
    return 0


def _print_results(summary):
    """The impeller's torque and power and the final mixing index, when the run has them."""
    imp, mix = summary.get("impeller"), summary.get("mixing")
    if imp:
        t, p, w = imp["torque_Nm"], imp["power_W"], imp["window"]
        print(f"impeller over {w['t_min']:.3g}-{w['t_max']:.3g} s: torque {t['mean']:.4g} +- {t['sem']:.2g} "
              f"N m, power {p['mean']:.4g} +- {p['sem']:.2g} W (mean +- standard error)")
    if mix and mix.get("lacey_final") is not None:
        print(f"Lacey mixing index at {mix['time_s']:.3g} s: {mix['lacey_final']:.3f} (plane halves), "
              f"{mix['lacey_final_height']:.3f} (height halves)")


def _output_options(a):
    from .study.disk import SAVE_FIELDS, parse_save_fields

    try:
        fields = SAVE_FIELDS if a.save_fields is None else parse_save_fields(a.save_fields)
    except ValueError as exc:
        raise _BadArguments(str(exc)) from None
    return {"save_fields": fields, "float32": a.float32}


def _disk_check(params, options, out, a):
    """The line saying the disk the run needs; a run (not a dry run) that the disk cannot
    hold is refused (exit 2)."""
    from .study.checkpoint import ResumeError, load_state
    from .study.disk import DiskSpaceError, check_disk, format_bytes, free_bytes
    from .study.procedure import disk_needed

    done = 0
    if a.resume:
        try:
            done = (load_state(out) or {}).get("frames_written", 0)
        except ResumeError:
            done = 0
    need = disk_needed(params, options, done)
    line = (f"disk: up to {format_bytes(need['total'])} (frames.h5 {format_bytes(need['frames_h5'])} "
            f"uncompressed, {'float32' if options.float32 else 'float64'} "
            f"{','.join(options.save_fields)}; trajectory.dcd {format_bytes(need['dcd'])}); "
            f"{format_bytes(free_bytes(out))} free")
    try:
        check_disk(out, need["total"])
    except DiskSpaceError as exc:
        if not a.dry_run:
            raise _BadArguments(str(exc)) from None
        line += " (not enough: the run would be refused)"
    return line


def _analyse(out):
    """Run openmmdem.analysis on ``out`` if that package is there; a failure is only a message."""
    try:
        from .analysis import analyze_run
    except Exception as exc:  # ImportError, or a broken module: the run itself is done
        print(f"analysis skipped (openmmdem.analysis is not available: {exc})")
        return
    try:
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            report = analyze_run(out)
        for w in caught:
            print(f"  analysis note: {w.message}")
    except Exception as exc:
        print(f"analysis skipped ({type(exc).__name__}: {exc})")
        return
    print(f"analysis: {len(report.files)} files in {report.out}")


# ------------------------------------------------------------------------------ validation

def _validation_run(run):
    """run() a validation study; its ValueErrors are bad arguments (exit status 2, one line)."""
    try:
        return run()
    except ValueError as exc:
        raise _BadArguments(str(exc)) from None


def _validation_files(v, result, out, name, plot):
    """Write a validation study's tables and figure into ``out``; exit status 0."""
    paths = v.write_results(result, out, name)
    png = plot(result, Path(out) / f"{name}.png")
    print(f"wrote {png}, {paths[0]}, {paths[1]}")
    return 0


def _drop(a):
    from .study import validation as v

    _check_platform(a.platform)
    _check_out(a.out)
    kw = {} if a.restitution is None else {"restitutions": a.restitution}
    for e in kw.get("restitutions", []):
        if not 0 < e <= 1:
            raise _BadArguments(f"restitution must be in (0, 1], got {e}")
    result = _validation_run(lambda: v.drop_test(timestep=a.timestep, drop_height=a.height, platform=a.platform, **kw))
    print(f"{'e':>5} {'eta N s/m':>10} {'theory':>7} {'Eq.10':>7} {'Eq.11':>7} {'Eq.11 g off':>11}")
    for r in result["rows"]:
        print(f"{r['e_requested']:5.2f} {r['eta']:10.4g} {r['e_theory']:7.4f} {r['e_velocity']:7.4f} "
              f"{r['e_height']:7.4f} {r['e_height_gravity_off']:11.4f}")
    return _validation_files(v, result, a.out, "drop", v.plot_drop_test)


def _timestep(a):
    from .study import validation as v

    _check_platform(a.platform)
    _check_out(a.out)
    kw = {} if a.Cs is None else {"Cs": a.Cs}
    for C in kw.get("Cs", []):
        if not C > 0:
            raise _BadArguments(f"C must be positive, got {C}")
    result = _validation_run(lambda: v.timestep_study(drop_height=a.height, platform=a.platform, **kw))
    print(f"{'C':>6} {'dt s':>10} {'error %':>9}")
    for r in result["rows"]:
        print(f"{r['C']:6.3f} {r['timestep']:10.3g} {r['error_percent']:9.4f}")
    return _validation_files(v, result, a.out, "timestep_study", v.plot_timestep_study)


def _analyze(argv):
    try:
        from .analysis import main as analysis_main
    except Exception as exc:
        print(f"openmmdem analyze: error: openmmdem.analysis is not available ({exc})", file=sys.stderr)
        return 2
    return analysis_main(argv)


# ------------------------------------------------------------------------------ entry point

def _one_line_warnings(prog):
    """Format warnings as ``prog: warning: message``, one line, without Python's file and source line
    (a formatter, not a new ``showwarning``, so code that records warnings still gets them)."""
    def format_warning(message, category, filename, lineno, line=None):
        return f"{prog}: warning: {' '.join(str(message).split())}\n"
    return format_warning


def main(argv=None):
    """Run the ``openmmdem`` command line.

    Parameters
    ----------
    argv : list of str, optional
        The arguments (default ``sys.argv[1:]``).

    Returns
    -------
    int
        The exit status: 0 ok, 2 bad arguments, 3 unstable run, 130 interrupted (Ctrl-C), 143
        terminated (SIGTERM).
    """
    argv = list(sys.argv[1:] if argv is None else argv)
    previous = warnings.formatwarning
    warnings.formatwarning = _one_line_warnings("openmmdem" + (f" {argv[0]}" if argv and not argv[0].startswith("-") else ""))
    try:
        return _main(argv)
    finally:
        warnings.formatwarning = previous


def _main(argv):
    if argv and argv[0] == "analyze":
        return _analyze(argv[1:])
    if argv and argv[0] == "sweep":  # its own parser: the base command's options pass through
        from .study.sweep_cli import main as sweep_main
        return sweep_main(argv[1:])
    if argv and argv[0] == "paraview":
        from .study.xdmf import main as paraview_main
        return paraview_main(argv[1:])
    if argv and argv[0] == "movie":
        from .analysis.movie import main as movie_main
        return movie_main(argv[1:])
    try:
        args = _parser().parse_args(argv)
    except SystemExit as exc:  # --help (0) or a bad argument (2, message already printed)
        return exc.code if isinstance(exc.code, int) else 2
    args.argv = argv
    try:
        if args.command in ("mipro", "granulator"):
            return _mipro(args)
        if args.command == "drop":
            return _drop(args)
        if args.command == "timestep-study":
            return _timestep(args)
    except _BadArguments as exc:
        print(f"openmmdem {args.command}: error: {exc}", file=sys.stderr)
        return 2
    return 2


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
