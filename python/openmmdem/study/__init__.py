"""The Mi-Pro study of Watson et al. as library functions (the ``openmmdem`` command uses them).

- :mod:`.presets` -- ``PAPER`` (Table 2 exactly) and ``QUICK`` parameters, SI units
- :mod:`.fill` -- the block of particles above the blades, with a hole for the shaft
- :mod:`.procedure` -- settle, jog, main run; ``run_mipro`` does all of it in a run directory
- :mod:`.granulator` -- a bowl and an impeller from mesh files (``openmmdem granulator``), or the
  built-in Mi-Pro, tested, placed and measured for the procedure
- :mod:`.output` -- trajectory.dcd (OpenMM's DCDReporter), topology.cif, frames.h5, summary.json
- :mod:`.xdmf` -- frames.xdmf, ParaView's view of frames.h5 (``openmmdem paraview``)
- :mod:`.checkpoint` -- periodic checkpoints and resume, bit for bit
- :mod:`.progress` -- a progress bar in simulated time (on a terminal only)
- :mod:`.guards` -- ``InstabilityError`` and the stability monitor
- :mod:`.validation` -- the drop test (Fig. 4) and the time-step study (Fig. 5)
- :mod:`.impacts` -- single-impact benchmarks of the Hertz-Mindlin model (Chung & Ooi 2011)
"""
from .checkpoint import ResumeError
from .fill import FillError, FillRegion, fill_block
from .guards import InstabilityError, StabilityMonitor
from .presets import PAPER, PRESETS, QUICK, TABLE2_KEYS, MiproParameters, preset
from .procedure import RunOptions, SettleWarning, build_scene, dry_run, jog, main_run, make_simulation, run_mipro, settle

__all__ = ["PAPER", "QUICK", "PRESETS", "TABLE2_KEYS", "MiproParameters", "preset", "FillError", "FillRegion",
           "fill_block", "InstabilityError", "StabilityMonitor", "ResumeError", "RunOptions", "SettleWarning",
           "build_scene", "make_simulation", "settle", "jog", "main_run", "run_mipro", "dry_run"]
