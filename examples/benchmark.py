"""Speed of openmm-dem on a settled Mi-Pro bed at 250 RPM: particle-steps per second per platform, path and
thread count, with the Reference platform in the same run as the yardstick and a breakdown of one step.

    python examples/benchmark.py                      # 4,000 and 18,000 particles (and --sizes 72000)
    python examples/benchmark.py --sizes 4000,18000,72000 --steps 400
    python examples/benchmark.py --shuffle            # particles numbered at random, as after a long run
    python examples/benchmark.py --stirred            # also the bed in its stirred state, 0.15 s after the start
    python examples/benchmark.py --sizes 18000 --stirred --tiles 2 --contact-models --list-factors 1.2,1.5,2
                                                      # the extra tables on the stirred state
    python examples/benchmark.py --quick              # small bed, few steps, < 60 s (the test suite runs it)
    python examples/benchmark.py --sizes 4000 --paths native --wet   # also the bed dry against wet (liquid bridges)

The bed: spheres of radius 1 mm (rho = 1750 kg/m^3, e = 0.9, mu = 0.3, k = 1e4 N/m, dt = 5.41e-6 s as in
Table 2) on a jittered face-centred-cubic lattice above the blades, outside the shaft (7 mm < r_xz < 33 mm),
settled on the native path with the impeller still for 0.2 s, then stirred at 250 RPM for 0.02 s (from
rest the first steps shake the bed loose and cost far more than the rest); both states are cached as .npz
files (``--cache``, default ~/.cache/openmmdem; the 72,000-particle bed takes about 7 minutes to make
here).  Every case starts from the stirred state, impeller angle included.  After 0.02 s the bed is still
close-packed; stirred for 0.1-0.2 s from rest it is fluidised (an 18,000-particle bed then holds about 0.4
contacts per particle but about 7.5 pair-list entries per particle), which is the state a long run spends
its time in: ``--stirred`` times that state too (``--stirred-time``, default 0.15 s), in the same run.  Beds above 18,000 particles sit in a bowl and impeller scaled up by
(N / 18,000)^(1/3), so the bed keeps its shape and the cost per particle can be compared.

Breakdown columns (milliseconds per step, from the engine's timers, OPENMMDEM_PROFILE): "build" is the
displacement check plus neighbour-list rebuilds averaged over the steps, "pairs" the particle contacts,
"walls" the wall contacts (with the reduction of the per-thread pair forces), and "other" everything else
in a step: the integrator's loops and, on the custom path, OpenMM's own per-step work (the float copy of
the positions, the clearing and summing of its force buffers) and the CustomNonbondedForce.  (With the
DemForce as the System's only force, the native path, the integrator evaluates it without OpenMM's
per-evaluation work.)
"""
import argparse
import gc
import warnings
import json
import os
import sys
import tempfile
import time

# numpy's BLAS threads spin after a call and would compete with the DEM threads for the cores.
for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import numpy as np  # noqa: E402

import openmmdem as dem  # noqa: E402
from openmmdem.geometry import MIPRO_AXIS, mipro_bowl, mipro_impeller  # noqa: E402
from openmmdem.motion import rotate_about_axis  # noqa: E402
from openmmdem.study.fill import FillRegion, fill_block  # noqa: E402

RADIUS = 1e-3
DT = 5.41e-6
RPM = 250.0
BASE_N = 18000


def scale_for(n):
    return max(1.0, (n / BASE_N) ** (1.0 / 3.0))


def meshes(scale):
    """Bowl and impeller of the Mi-Pro scene, lengths times ``scale`` (triangle counts grow with area)."""
    s2 = scale * scale
    bowl = mipro_bowl(triangles=int(round(428 * s2)), radius=0.036 * scale, height=0.065 * scale)
    impeller = mipro_impeller(triangles=int(round(868 * s2)), hub_radius=0.005 * scale, tip_radius=0.033 * scale,
                              blade_top=0.018 * scale, blade_thickness=0.002 * scale,
                              floor_clearance=0.0005 * scale, shaft_top=0.060 * scale)
    return bowl, impeller


def fill(n, scale, seed=1):
    """n centres as the study fills the bowl (a block above the blades), in a bowl scaled by ``scale``."""
    region = FillRegion(bowl_radius=0.036 * scale, bowl_height=0.065 * scale, floor=0.018 * scale,
                        hub_radius=0.005 * scale)
    return fill_block(n, RADIUS, region, seed=seed)


def tile_offsets(tiles, spacing=0.08, rows=None):
    """Where the copies of a scene go when it is tiled ``tiles`` x ``rows`` side by side (``rows`` defaults
    to ``tiles``; ``spacing`` m apart, more than a bowl's width)."""
    rows = tiles if rows is None else rows
    return np.array([(spacing * a, 0.0, spacing * b) for a in range(tiles) for b in range(rows)])


def tile_count(variant):
    """How many copies of the bed a benchmark case's variant holds (its ``tiles`` x ``tile_rows``)."""
    tiles = variant.get("tiles", 1)
    return tiles * variant.get("tile_rows", tiles)


def make_scene(x, v, w, scale, rpm, normal_force, friction=0.3, rolling_friction=0.0, moving=True, walls=True,
               impeller_angle=0.0, tiles=1, tile_rows=None, contact_model="linear", normal_law=None, liquid_bridge=None,
               neighbor_list_factor=1.5):
    """The Mi-Pro bed; with tiles > 1, tiles x tile_rows copies of it side by side (tile_rows defaults to
    tiles), each in its own bowl with its own impeller (the same physics per particle at that many times the
    particles).  With
    contact_model="hertz_mindlin" every material has E = 1e7 Pa and nu = 0.3 (HERTZ_MODULI)."""
    hertz = contact_model == "hertz_mindlin"
    scene = dem.Scene(stiffness=None if hertz else 1e4, normal_force=normal_force, contact_model=contact_model,
                      normal_law=normal_law, neighbor_list_factor=neighbor_list_factor)
    moduli = HERTZ_MODULI if hertz else {}
    granule = dem.Material(density=1750.0, restitution=0.9, friction=friction, rolling_friction=rolling_friction,
                           name="granule", liquid_bridge=liquid_bridge, **moduli)
    steel = dem.Material(density=7800.0, restitution=0.9, friction=friction, rolling_friction=rolling_friction,
                         name="steel", **moduli)
    offsets = tile_offsets(tiles, rows=tile_rows)
    scene.add_particles(np.concatenate([x + o for o in offsets]), radius=RADIUS, material=granule,
                        velocities=None if v is None else np.concatenate([v] * len(offsets)),
                        angular_velocities=None if w is None else np.concatenate([w] * len(offsets)))
    if walls:
        bowl, impeller = meshes(scale)
        if impeller_angle != 0.0:
            # the impeller where the stirring left it (a moving one turns on from there), so that the
            # placement check at the simulation's start sees the blades where the particles saw them
            impeller = impeller.copy()
            impeller.vertices = rotate_about_axis(impeller.vertices, impeller_angle, MIPRO_AXIS)
        for k, o in enumerate(offsets):
            suffix = f" {k}" if len(offsets) > 1 else ""
            scene.add_mesh(bowl.copy().apply_translation(o), steel, name="bowl" + suffix)
            scene.add_mesh(impeller.copy().apply_translation(o), steel,
                           motion=dem.Rotation(rpm=rpm, axis=MIPRO_AXIS, origin=o) if moving else None, name="impeller" + suffix)
    return scene


HERTZ_MODULI = dict(youngs_modulus=1e7, poisson_ratio=0.3)
# the built-in Hertz-Mindlin normal force written as a user's law (SI), to time the law's evaluator
HERTZ_MINDLIN_LAW = "4/3*E*sqrt(R)*delta^1.5 - 2*sqrt(5/6)*beta*sqrt(2*E*sqrt(R*delta)*m)*ddelta"
CONTACT_MODELS = [
    ("linear (the paper's)", {}),
    ("Hertz-Mindlin", {"contact_model": "hertz_mindlin"}),
    ("Hertz-Mindlin, normal force as normal_law", {"contact_model": "hertz_mindlin", "normal_law": HERTZ_MINDLIN_LAW}),
]

# What "model only what a scene requires" buys: the same bed with one term more or less.  The Mi-Pro
# scene has friction, no rolling friction and a moving impeller; a frictionless free fall has no walls.
OMISSIONS = [
    ("Mi-Pro bed as in the paper", {}),
    ("+ rolling friction 0.05", {"rolling_friction": 0.05}),
    ("- friction (no history)", {"friction": 0.0}),
    ("- impeller motion (static mesh)", {"moving": False}),
    ("frictionless, no walls (free fall)", {"friction": 0.0, "walls": False}),
]


def settled_bed(n, cache, settle_time, threads, log):
    """Positions, velocities and spins of a bed of n particles settled with the impeller still (cached)."""
    scale = scale_for(n)

    def make():
        sim = make_scene(fill(n, scale), None, None, scale, 0.0, "native").simulation(
            timestep=DT, platform="CPU", threads=threads)
        steps = _step_with_progress(sim, settle_time, f"settling {n} particles (cached afterwards)")
        log(f"settled {n} particles for {settle_time:g} s ({steps} steps); max speed "
            f"{np.linalg.norm(sim.velocities, axis=1).max():.3f} m/s, top {sim.positions[:, 1].max() * 1e3:.1f} mm")
        return dict(x=sim.positions, v=sim.velocities, w=sim.angular_velocities)

    bed = _cached(os.path.join(cache, f"mipro_bed_n{n}_t{settle_time:g}_v2.npz"), make)
    return bed["x"], bed["v"], bed["w"], scale


def stirred_bed(n, cache, settle_time, stir_time, threads, log):
    """The settled bed after ``stir_time`` s at 250 RPM (cached): positions, velocities, spins, impeller angle.

    Started from rest, the impeller shakes the whole bed loose within a few milliseconds (the pair contacts
    of 18,000 particles fall from 40,000 to about 3,000 in 1,000 steps), so the first steps cost far more
    than the rest; timing a stirred bed keeps every case, the Reference yardstick included, on the same
    kind of state.
    """
    x, v, w, scale = settled_bed(n, cache, settle_time, threads, log)
    if stir_time <= 0.0:
        return x, v, w, 0.0, scale

    def make():
        sim = make_scene(x, v, w, scale, RPM, "native").simulation(timestep=DT, platform="CPU", threads=threads)
        steps = _step_with_progress(sim, stir_time, f"stirring {n} particles at {RPM:g} RPM (cached afterwards)")
        log(f"stirred {n} particles at {RPM:g} RPM for {stir_time:g} s ({steps} steps); mean speed "
            f"{np.linalg.norm(sim.velocities, axis=1).mean():.3f} m/s, {sim.contact_statistics['pair_contacts']} pair contacts")
        return dict(x=sim.positions, v=sim.velocities, w=sim.angular_velocities, angle=sim.mesh_angle(1))

    bed = _cached(os.path.join(cache, f"mipro_bed_n{n}_t{settle_time:g}_stir{stir_time:g}_v3.npz"), make)
    return bed["x"], bed["v"], bed["w"], float(bed["angle"]), scale


def _cached(path, make):
    """The arrays stored at ``path``, or make() them and store them there (written whole, then renamed)."""
    if os.path.exists(path):
        with np.load(path) as data:
            return dict(data)
    arrays = make()
    os.makedirs(os.path.dirname(path), exist_ok=True)
    tmp = path + ".tmp.npz"
    np.savez(tmp, **arrays)
    os.replace(tmp, path)
    return arrays


def shuffled(bed, seed=7):
    """The same bed with its particles numbered at random: the memory order a long, well-mixed run ends in."""
    x, v, w, angle, scale = bed
    order = np.random.default_rng(seed).permutation(len(x))
    return x[order], v[order], w[order], angle, scale


def _step_with_progress(sim, seconds, what, chunk=500):
    """Step through ``seconds`` in chunks under a progress bar on stderr (the 72,000-particle bed takes
    minutes); returns the number of steps."""
    from tqdm import tqdm
    steps = int(round(seconds / DT))
    with tqdm(total=steps, desc=what, unit="step", file=sys.stderr, disable=None, leave=False) as bar:
        for done in range(0, steps, chunk):
            sim.step(min(chunk, steps - done))
            bar.update(min(chunk, steps - done))
    return steps


# A wet bed: water bridges (gamma = 0.072 N/m, theta = 0) of 1e-11 m^3 each (0.24 % of a granule's volume;
# rupture distance 0.22 mm), on the granules, so also with the walls.
WET_BRIDGE = dict(volume=1e-11, surface_tension=0.072, contact_angle=0.0)


def interleaved_chunks(bed, cases, threads, steps, chunk=100, warmup=20):
    """Time the (label, variant) cases in one run, their simulations alive side by side and stepped in turn,
    `chunk` steps each, until each has done `steps`: a burst of the machine's noise (seconds long on a shared
    machine) then falls on every case alike.  Returns {label: row}; each row also has "chunk_ratios", the
    time of each of its chunks over the first case's chunk of the same round."""
    live = {label: start_case(bed, "CPU", "native", threads, **variant) for label, variant in cases}
    for case in live.values():
        case["sim"].step(warmup)
    times = {label: [] for label in live}
    for done in range(0, steps, chunk):
        for label, case in live.items():
            n = min(chunk, steps - done)
            start = time.perf_counter()
            case["sim"].step(n)
            times[label].append(time.perf_counter() - start)
    first = next(iter(times.values()))
    rows = {}
    for label in list(live):
        rows[label] = finish_case(live.pop(label), steps, sum(times[label]))
        rows[label]["chunk_ratios"] = [t / t0 for t, t0 in zip(times[label], first)]
    return rows


def interleaved_medians(bed, cases, threads, steps):
    """Time each (label, variant) case three times, the cases interleaved (a shared machine drifts), and
    return {label: the median run}."""
    runs = {label: [] for label, _ in cases}
    for _ in range(3):
        for label, variant in cases:
            runs[label].append(run_case(bed, "CPU", "native", threads, steps, **variant))
    return {label: sorted(rs, key=lambda row: row["rate"])[1] for label, rs in runs.items()}


def run_case(bed, platform, path, threads, steps, warmup=20, properties=None, **variant):
    """Time `steps` steps at 250 RPM; returns a dict for the table (`properties`: the platform's)."""
    case = start_case(bed, platform, path, threads, properties, **variant)
    sim = case["sim"]
    sim.step(warmup)
    counted = sim.device_counters
    start = time.perf_counter()
    sim.step(steps)
    wall = time.perf_counter() - start
    if counted is not None:   # a GPU platform: what the timed steps asked of the device, per step
        after = sim.device_counters
        counted = {k: (after[k] - counted[k]) / steps for k in after if k != "steps"}
    del sim
    return finish_case(case, steps, wall, counted)


def start_case(bed, platform, path, threads, properties=None, **variant):
    """The case's simulation from the bed, its engine profiling to a file: a dict for finish_case."""
    x, v, w, angle, scale = bed
    n = len(x) * tile_count(variant)
    profile = tempfile.NamedTemporaryFile(prefix="openmmdem-profile-", suffix=".jsonl", delete=False)
    profile.close()
    os.environ["OPENMMDEM_PROFILE"] = profile.name
    try:
        scene = make_scene(x, v, w, scale, RPM, path, impeller_angle=angle, **variant)
        with warnings.catch_warnings():
            # a stirred bed has particles in contact, some overlapping by more than 1 %: expected here
            warnings.filterwarnings("ignore", message=".*overlap.*initially.*")
            sim = scene.simulation(timestep=DT, platform=platform, threads=threads if platform == "CPU" else None,
                                   properties=properties)
    finally:
        del os.environ["OPENMMDEM_PROFILE"]
    return dict(sim=sim, profile=profile, n=n, scale=scale, platform=platform, path=path, threads=threads, variant=variant)


def finish_case(case, steps, wall, counted=None):
    """The table's row of a case of start_case timed for `steps` steps in `wall` seconds.  Its simulation is
    taken out of `case` and closed, so that the engine writes its profile: hold no other reference to it."""
    sim = case.pop("sim")
    profile, n, scale, platform, path, threads, variant = (case[k] for k in ("profile", "n", "scale", "platform", "path",
                                                                              "threads", "variant"))
    stats = sim.contact_statistics
    x_end = sim.positions
    outside = int(np.sum((np.hypot(x_end[:, 0], x_end[:, 2]) > 0.036 * scale + RADIUS) | (x_end[:, 1] < -RADIUS)))
    del sim
    gc.collect()
    with open(profile.name) as f:
        lines = [json.loads(line) for line in f if line.strip()]
    os.remove(profile.name)
    p = lines[-1] if lines else None
    row = dict(N=n, platform=platform, path=path, threads=threads if platform == "CPU" else 1, steps=steps,
               wall=wall, rate=n * steps / wall, stats=stats, device_per_step=counted, outside=outside if tile_count(variant) == 1 else None)
    if p is not None:
        # The engine timed the warm-up steps too: per-evaluation means (one evaluation per step).
        per = 1e3 / p["evaluations"]
        row.update(build=(p["check_s"] + p["build_s"]) * per, pairs=p["pairs_s"] * per, walls=p["walls_s"] * per,
                   engine=p["total_s"] * per, builds=p["builds"], evaluations=p["evaluations"],
                   engine_threads=p["threads"], near_builds=p.get("near_builds"), pair_entries=p.get("pair_entries"),
                   unmeasured=p.get("unmeasured"),
                   near_entries=p.get("near_entries"), wall_candidates=p.get("wall_candidates"),
                   near_wall_entries=p.get("near_wall_entries"), near_wall_remakes=p.get("near_wall_remakes"))
        # one list rebuild, ms: the whole of it, and its pair list and wall candidates (the first build, from
        # scratch, counts among the latter two)
        if p["builds"]:
            row.update(rebuild=1e3 * p["build_s"] / p["builds"])
        if "pair_list_s" in p:
            row.update(pair_list=1e3 * p["pair_list_s"] / (p["builds"] + 1), wall_list=1e3 * p["wall_list_s"] / (p["builds"] + 1))
        row["other"] = 1e3 * wall / steps - row["engine"]
    return row


def time_cnb_alone(bed, threads, steps):
    """ms per step of the custom path's CustomNonbondedForce on its own: the bed's particles in a System with
    only that force, stepped by OpenMM's VerletIntegrator on the CPU platform (what the custom path adds)."""
    import openmm
    from openmmdem.scene import SPRING_ENERGY
    from openmmdem.units import to_openmm
    x, v, _, _, _ = bed
    system = openmm.System()
    spring = openmm.CustomNonbondedForce(SPRING_ENERGY)
    spring.addGlobalParameter("dem_k", to_openmm(1e4, "stiffness"))
    spring.addPerParticleParameter("radius")
    r = to_openmm(RADIUS, "length")
    mass = to_openmm(1750.0 * 4.0 / 3.0 * np.pi * RADIUS**3, "mass")
    for _ in range(len(x)):
        system.addParticle(mass)
        spring.addParticle([r])
    spring.setNonbondedMethod(openmm.CustomNonbondedForce.CutoffNonPeriodic)
    spring.setCutoffDistance(2.0 * r)
    system.addForce(spring)
    integrator = openmm.VerletIntegrator(to_openmm(DT, "time"))
    context = openmm.Context(system, integrator, openmm.Platform.getPlatformByName("CPU"), {"Threads": str(threads)})
    context.setPositions(to_openmm(x, "length"))
    context.setVelocities(to_openmm(v, "velocity"))
    integrator.step(20)
    start = time.perf_counter()
    integrator.step(steps)
    return 1e3 * (time.perf_counter() - start) / steps


def fmt_table(rows, yardstick):
    head = (f"{'scene':<14}{'N':>7} {'platform':<10}{'path':<8}{'thr':>4}{'steps':>7}{'wall s':>8}"
            f"{'p-steps/s':>11}{'x Ref':>7}{'build':>8}{'pairs':>8}{'walls':>8}{'other':>8}  (ms/step)")
    out = [head, "-" * len(head)]
    for r in rows:
        ref = yardstick.get(r["N"])
        ratio = r["rate"] / ref if ref else float("nan")
        scene = "mipro" if r["N"] <= BASE_N else f"mipro x{scale_for(r['N']):.2f}"
        out.append(f"{scene:<14}{r['N']:>7} {r['platform']:<10}{r['path']:<8}{r['threads']:>4}{r['steps']:>7}"
                   f"{r['wall']:>8.2f}{r['rate']:>11.3g}{ratio:>7.2f}{r.get('build', float('nan')):>8.3f}"
                   f"{r.get('pairs', float('nan')):>8.3f}{r.get('walls', float('nan')):>8.3f}"
                   f"{r.get('other', float('nan')):>8.3f}")
    return "\n".join(out)


def gpu_rows(args, sizes, steps, stir, bed_for, log):
    """The GPU platform's rows: every size and precision (with --tiles, the first size tiled instead); each row
    printed (and appended to --json) as soon as it is measured, so that a run cut short keeps what it did."""
    rows = []
    precisions = [p.strip() for p in args.precision.split(",")]
    cases = [(sizes[0], args.tiles)] if args.tiles > 1 else [(n, 1) for n in sizes]
    for n, tiles in cases:
        bed = bed_for(n)
        for precision in precisions:
            r = run_case(bed, args.gpu, "native", None, steps, properties={"Precision": precision}, tiles=tiles)
            r["precision"] = precision
            rows.append(r)
            print(f"{args.gpu} {precision}: N = {r['N']:>8} ({tiles}x{tiles} tiles of {n}), {steps} steps, "
                  f"{1e6 * r['wall'] / steps:9.1f} us/step, {r['rate']:.3g} particle-steps/s, "
                  f"{r['stats']['neighbor_list_builds']} list builds, {r['stats']['pair_contacts']} pair contacts, "
                  f"{r['outside'] if r['outside'] is not None else '-'} outside the bowl", flush=True)
            d = r["device_per_step"]
            print(f"  per step: {d['launches']:.2f} launches, {d['clears']:.2f} clears, {d['uploads']:.3f} uploads, "
                  f"{d['downloads']:.3f} downloads", flush=True)
            if args.json:
                with open(args.json, "a") as f:
                    f.write(json.dumps({k: v for k, v in r.items() if k != "stats"} | {"stats": dict(r["stats"])}) + "\n")
    return rows


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--sizes", default="4000,18000", help="comma-separated particle counts (default 4000,18000)")
    ap.add_argument("--steps", type=int, default=500, help="timed steps per CPU case (default 500)")
    ap.add_argument("--reference-steps", type=int, default=100, help="timed steps of the Reference yardstick")
    ap.add_argument("--threads", default=None, help="comma-separated thread counts (default 1 and all cores)")
    ap.add_argument("--paths", default="native,custom", help="native and/or custom")
    ap.add_argument("--settle-time", type=float, default=0.2, help="settling time in s (default 0.2)")
    ap.add_argument("--stir-time", type=float, default=0.02,
                    help="time in s at 250 RPM before the timed steps (default 0.02; 0 times the bed at rest)")
    ap.add_argument("--stirred", action="store_true",
                    help="also time the bed in its stirred state, after --stirred-time s at 250 RPM from rest")
    ap.add_argument("--stirred-time", type=float, default=0.15,
                    help="time in s at 250 RPM before the timed steps of --stirred (default 0.15)")
    ap.add_argument("--cache", default=os.path.join(os.path.expanduser("~"), ".cache", "openmmdem"))
    ap.add_argument("--shuffle", action="store_true",
                    help="number the particles at random (as after a long, well-mixed run) instead of in fill order")
    ap.add_argument("--cnb-alone", action="store_true",
                    help="also time the custom path's CustomNonbondedForce alone (a VerletIntegrator Context)")
    ap.add_argument("--quick", action="store_true", help="1,000 particles, few steps (a smoke test, < 60 s)")
    ap.add_argument("--repeat", type=int, default=1,
                    help="time each CPU case this many times and keep the fastest (other jobs on a shared "
                         "machine slow single runs down by up to 2x); the --tiles and --contact-models tables step "
                         "their cases in turn instead, a chunk of steps at a time, which this machine's noise "
                         "falls on alike")
    ap.add_argument("--json", default=None, help="also write the rows to this file")
    ap.add_argument("--tiles", type=int, default=0,
                    help="also time the first size's bed alone, as TILES copies in a row and as TILES x TILES copies "
                         "side by side, each in its own bowl: the same physics per particle, so a growing cost per "
                         "particle is the code's or the memory's")
    ap.add_argument("--contact-models", action="store_true",
                    help="also time the first size with the linear model, Hertz-Mindlin (E = 1e7 Pa, nu = 0.3) and "
                         "Hertz-Mindlin with its normal force given as an expression, the cases stepped in turn a chunk of steps "
                         "at a time")
    ap.add_argument("--list-factors", default=None,
                    help="also time the first size with these comma-separated neighbour-list factors k_ab (the "
                         "list's skin is (k_ab - 1) x the diameter; default 1.5), interleaved, fastest of --repeat")
    ap.add_argument("--gpu", default=None, metavar="OpenCL|CUDA",
                    help="time only this GPU platform (beds settled on the CPU platform as usual), in each --precision")
    ap.add_argument("--precision", default="mixed", help="comma-separated GPU precisions (mixed, double; default mixed)")
    ap.add_argument("--omissions", action="store_true",
                    help="also time the first size with one term more or less (what modelling only what a scene needs buys)")
    ap.add_argument("--wet", action="store_true",
                    help="also time the first size dry and wet (water bridges of 1e-11 m^3 on the granules), "
                         "interleaved, median of 3: the liquid bridges' cost per particle-step")
    args = ap.parse_args(argv)
    cores = os.cpu_count() or 1
    if args.quick:
        sizes, steps, ref_steps, settle, stir, stirred = [1000], 40, 20, 0.01, 0.001, 0.003
    else:
        sizes = [int(s) for s in args.sizes.split(",")]
        steps, ref_steps, settle, stir = args.steps, args.reference_steps, args.settle_time, args.stir_time
        stirred = args.stirred_time
    # the states timed: today's (stirred briefly), and with --stirred the fluidised one
    stirs = [stir] + ([stirred] if args.stirred or args.quick else [])
    threads = sorted({1, cores}) if args.threads is None else [int(t) for t in args.threads.split(",")]
    paths = [p.strip() for p in args.paths.split(",")]

    def log(msg):
        print(msg, file=sys.stderr, flush=True)

    def bed_for(n, stir_time=stir):
        bed = stirred_bed(n, args.cache, settle, stir_time, cores, log)
        return shuffled(bed) if args.shuffle else bed

    if args.gpu:
        return gpu_rows(args, sizes, steps, stir, bed_for, log)
    all_rows = []
    for stir_time in stirs:
        rows, yardstick = [], {}
        for n in sizes:
            bed = bed_for(n, stir_time)
            ref = run_case(bed, "Reference", "native", 1, ref_steps)
            yardstick[n] = ref["rate"]
            rows.append(ref)
            for path in paths:
                for t in threads:
                    runs = [run_case(bed, "CPU", path, t, steps) for _ in range(max(1, args.repeat))]
                    rows.append(max(runs, key=lambda row: row["rate"]))
                    rates = ", ".join(f"{r['rate']:.3g}" for r in runs)
                    log(f"N={n} stirred {stir_time:g} s {path} threads={t}: {rates} particle-steps/s")
        for r in rows:
            r["stir_time"] = stir_time
        all_rows += rows
        contacts = ", ".join(f"N = {r['N']}: {r['stats']['pair_contacts'] / r['N']:.2f} pair contacts per particle"
                             for r in rows if r["platform"] == "Reference")
        print(f"openmm-dem benchmark: settled Mi-Pro bed stirred for {stir_time:g} s ({contacts}), {RPM:g} RPM, "
              f"dt {DT:g} s, {cores} cores" + (f"; CPU cases the fastest of {args.repeat} runs" if args.repeat > 1 else ""))
        print(fmt_table(rows, yardstick) + "\n")
    rows = all_rows
    if args.cnb_alone or args.quick:
        print("\nThe custom path's CustomNonbondedForce alone (OpenMM VerletIntegrator, CPU platform, same beds):")
        for n in sizes:
            bed = bed_for(n)
            times = ", ".join(f"{t} threads {time_cnb_alone(bed, t, steps):.3f} ms/step" for t in threads)
            print(f"  N = {n}: {times}")
    # The extra tables time the last state: the stirred one with --stirred.
    extra_stir = stirs[-1]
    if args.tiles > 1 or args.quick:
        # The bed of the first size, k copies of it in a row and k x k copies, each in its own bowl: every copy
        # has the same contacts, walls and rebuilds, so what the cost per particle does is the code's (and the
        # memory's) doing, not the physics'.  The row has the single bed's cross-section across the cell grid's
        # slowest axis, the square k times it: if the cost per particle followed the shape, not the number of
        # particles, the row would cost as the single bed.  A larger bowl at the same RPM stirs harder.
        k = args.tiles if args.tiles > 1 else 2
        bed = bed_for(sizes[0], extra_stir)
        chunk = max(1, steps // 20)
        print(f"\nThe bed of {sizes[0]} stirred for {extra_stir:g} s, tiled in copies of its bowl (CPU native, {cores} "
              f"threads, {steps} steps, the three stepped in turn {chunk} steps at a time): ns per particle-step, and the "
              f"cost per particle-step against the single bed's (the whole run's; the median and middle half of the chunks')")
        shapes = [("1x1", {"tiles": 1}), (f"{k}x1", {"tiles": k, "tile_rows": 1}), (f"{k}x{k}", {"tiles": k})]
        tiled = interleaved_chunks(bed, shapes, cores, steps, chunk=chunk)
        single = tiled["1x1"]
        for shape, variant in shapes:
            r = tiled[shape]
            copies = tile_count(variant)
            # a chunk's time ratio over the particle ratio: the cost per particle-step against the single bed's
            q1, q2, q3 = np.percentile(r["chunk_ratios"], [25, 50, 75]) / copies
            print(f"  {shape} = {r['N']:>7} particles: {1e9 / r['rate']:6.1f} ns  x{single['rate'] / r['rate']:5.2f} "
                  f"(chunks {q2:4.2f}, {q1:4.2f}-{q3:4.2f})  (build {r['build']:.3f}, pairs {r['pairs']:.3f}, walls "
                  f"{r['walls']:.3f}, other {r['other']:.3f} ms/step; {r['stats']['pair_contacts']} pair contacts, "
                  f"{r['builds']} builds)")
    if args.contact_models or args.quick:
        bed = stirred_bed(sizes[0], args.cache, settle, extra_stir, cores, log)
        chunk = max(1, steps // 20)
        print(f"\nContact models: N = {sizes[0]}, CPU native, {cores} threads, {steps} steps from the same bed stirred "
              f"for {extra_stir:g} s at dt {DT:g} s, the cases stepped in turn {chunk} steps at a time (the contacts "
              f"differ because the physics does); cost: the whole run's, and the median and middle half of the "
              f"chunks' against the first case's chunk of the same turn")
        rows = interleaved_chunks(bed, CONTACT_MODELS, cores, steps, chunk=chunk)
        base = None
        for label, r in rows.items():
            base = base or r["rate"]
            st = r["stats"]
            q1, q2, q3 = np.percentile(r["chunk_ratios"], [25, 50, 75])
            print(f"  {label:<44}{r['rate']:>11.3g} p-steps/s  cost x{base / r['rate']:5.2f} (chunks {q2:4.2f}, "
                  f"{q1:4.2f}-{q3:4.2f})  pairs {r.get('pairs', float('nan')):6.3f} walls {r.get('walls', float('nan')):6.3f} "
                  f"ms/step  contacts {st['pair_contacts']:>6} pairs  max overlap {st['max_overlap'] / (2 * RADIUS):.2%} "
                  f"of d  outside the bowl {r['outside']}")
    if args.omissions or args.quick:
        bed = stirred_bed(sizes[0], args.cache, settle, stir, cores, log)
        print(f"\nModel only what a scene requires: N = {sizes[0]}, CPU native, {cores} threads, {steps} steps "
              f"from the same stirred bed (median of 3; the contacts differ because the physics does)")
        base = None
        for label, variant in OMISSIONS:
            # a shared machine is noisy: the median of three runs
            runs = [run_case(bed, "CPU", "native", cores, steps, **variant) for _ in range(3)]
            r = sorted(runs, key=lambda row: row["rate"])[1]
            base = base or r["rate"]
            st = r["stats"]
            print(f"  {label:<38}{r['rate']:>11.3g} p-steps/s  x{r['rate'] / base:5.2f}  engine "
                  f"{r.get('engine', float('nan')):6.3f} ms/step  contacts {st['pair_contacts']:>6} pairs "
                  f"{st['wall_face_contacts'] + st['wall_edge_contacts'] + st['wall_vertex_contacts']:>5} walls  "
                  f"history slots {st['tangential_history_slots']}")
    if args.list_factors:
        factors = [float(f) for f in args.list_factors.split(",")]
        bed = bed_for(sizes[0], extra_stir)
        print(f"\nNeighbour-list factor k_ab: N = {sizes[0]} stirred for {extra_stir:g} s, CPU native, {cores} threads, "
              f"{steps} steps, interleaved, fastest of {max(1, args.repeat)} (the trajectory differs only in round-off: "
              f"the list's cell order sets the order of the force sums)")
        factor_runs = {f: [] for f in factors}
        for _ in range(max(1, args.repeat)):
            for f in factors:
                factor_runs[f].append(run_case(bed, "CPU", "native", cores, steps, neighbor_list_factor=f))
        for f in factors:
            r = max(factor_runs[f], key=lambda row: row["rate"])
            print(f"  k_ab = {f:<5g}{r['rate']:>11.3g} p-steps/s  build {r['build']:.3f} pairs {r['pairs']:.3f} walls "
                  f"{r['walls']:.3f} other {r['other']:.3f} ms/step; {r['builds']} builds in {r['evaluations']} steps, "
                  f"{r['pair_entries']} list entries, {r['near_entries']} near, {r['near_builds']} near-list builds")
    if args.wet:
        bed = stirred_bed(sizes[0], args.cache, settle, stir, cores, log)
        print(f"\nDry and wet: N = {sizes[0]}, CPU native, {cores} threads, {steps} steps from the same stirred bed, "
              f"interleaved, median of 3 (wet: water bridges of {WET_BRIDGE['volume']:g} m^3; the bridges form as the "
              f"granules touch)")
        cases = [("dry (the paper's)", {}), ("wet", {"liquid_bridge": dem.LiquidBridge(**WET_BRIDGE)})]
        medians = interleaved_medians(bed, cases, cores, steps)
        base = None
        for label, r in medians.items():
            base = base or r["rate"]
            st = r["stats"]
            print(f"  {label:<20}{r['rate']:>11.3g} p-steps/s  cost x{base / r['rate']:5.2f}  {1e9 / r['rate']:6.1f} ns per "
                  f"particle-step  pairs {r.get('pairs', float('nan')):6.3f} walls {r.get('walls', float('nan')):6.3f} "
                  f"build {r.get('build', float('nan')):6.3f} ms/step  contacts {st['pair_contacts']:>6} pairs  "
                  f"bridges {st.get('liquid_bridges', 0):>6}  outside the bowl {r['outside']}")
    if args.json:
        with open(args.json, "w") as f:
            json.dump([{k: v for k, v in r.items() if k != "stats"} for r in rows], f, indent=1)
    return rows


if __name__ == "__main__":
    main()
