"""Analysis of openmm-dem runs: the results processing of Watson et al., sections 3.7 and 4.

Pure Python (numpy, scipy, h5py, mdtraj, trimesh, matplotlib), SI units, y vertical, the
bowl floor at y = 0 and the impeller axis the y axis (turning either way: Eq. 17 is positive in
the impeller's own sense).  ``analyze_run(run_dir)`` does it all;
the pieces stream save points in chunks and can be used on their own:

- :mod:`.io` -- load_run, Run, Frames, Mesh, AnalysisError
- :mod:`.frames` -- impeller_motion, to_blade_frame (section 3.7's blade-relative frame)
- :mod:`.grids`, :mod:`.sections` -- horizontal (Fig. 9) and vertical (Fig. 10) sections
- :mod:`.profiles` -- tangential velocity against radius (Eq. 17, Fig. 11)
- :mod:`.cutcell`, :mod:`.packing` -- Eq. 18 with cut-cell volumes (Figs. 12, 13)
- :mod:`.nearwall` -- the camera cell of section 3.6 (Fig. 7)
- :mod:`.figures` -- the pictures; :mod:`.params_chart` -- Fig. 3 (needs openmmdem.contact)
- :mod:`.movie` -- ``openmmdem movie``: an animation of a run (side and top views by speed)
"""
from .cutcell import CutCellVolumes, ExcludedRegion, box_free_volumes, wedge_free_volumes
from .cylindrical import polar_angle, radial_component, radial_distance, tangential_component
from .frames import BladeFrames, ImpellerMotion, blade_centre_angle, impeller_motion, to_blade_frame
from .grids import HorizontalGrid, VerticalGrid
from .io import AnalysisError, Frames, Mesh, Run, load_run
from .nearwall import NearWallAccumulator, NearWallVelocity, NearWallWindow
from .packing import PackingDensity, packing_density
from .profiles import PAPER_HEIGHTS, ProfileAccumulator, TangentialProfile
from .report import AnalysisReport, analyze_run, main
from .sections import SectionAccumulator, SectionAverages
