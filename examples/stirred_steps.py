"""Step the benchmark's stirred Mi-Pro bed: a fixed workload to run under a profiler or an instruction counter.

    python examples/stirred_steps.py --steps 100 --threads 1
    valgrind --tool=cachegrind --cache-sim=yes python examples/stirred_steps.py --steps 100 --threads 1
    python examples/stirred_steps.py --size 4000 --contact-model hertz_mindlin

The bed is examples/benchmark.py's: 18,000 particles (or --size) settled for 0.2 s and stirred at 250 RPM
from rest for 0.15 s with the linear model (made and cached by that script's functions on first use, about
two minutes here), then stepped with --contact-model on the CPU platform's native path; the wall time per
step is printed.  On a machine whose timings vary from run to run, counted instructions (cachegrind's Ir
per function) compare two builds reproducibly where wall time cannot.  What the steps alone cost is the
count of a run less that of the same run with --steps 0 (the setup and the 20 warm-up steps).
"""
import argparse
import os
import sys
import time
import warnings

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import benchmark as bench  # noqa: E402


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--steps", type=int, default=100, help="steps after 20 warm-up steps (default 100)")
    ap.add_argument("--threads", type=int, default=1, help="CPU threads (default 1)")
    ap.add_argument("--stirred-time", type=float, default=0.15, help="stirring before the steps, s (default 0.15)")
    ap.add_argument("--size", type=int, default=bench.BASE_N, help=f"particles (default {bench.BASE_N})")
    ap.add_argument("--contact-model", choices=["linear", "hertz_mindlin"], default="linear",
                    help="the contact model of the timed steps (default linear; hertz_mindlin: the benchmark's "
                         "E = 1e7 Pa, nu = 0.3)")
    ap.add_argument("--cache", default=os.path.join(os.path.expanduser("~"), ".cache", "openmmdem"))
    args = ap.parse_args(argv)
    n = args.size
    x, v, w, angle, scale = bench.stirred_bed(n, args.cache, 0.2, args.stirred_time, args.threads, print)
    scene = bench.make_scene(x, v, w, scale, bench.RPM, "native", impeller_angle=angle, contact_model=args.contact_model)
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message=".*overlap.*initially.*")
        sim = scene.simulation(timestep=bench.DT, platform="CPU", threads=args.threads)
    sim.step(20)
    start = time.perf_counter()
    sim.step(args.steps)
    wall = time.perf_counter() - start
    if args.steps > 0:
        print(f"{args.steps} steps of {n} particles ({args.contact_model}) on {args.threads} thread(s): "
              f"{1e3 * wall / args.steps:.3f} ms per step, {n * args.steps / wall:.3g} particle-steps/s")


if __name__ == "__main__":
    main()
