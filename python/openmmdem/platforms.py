"""Which OpenMM platforms openmmdem has DemForce/DemIntegrator kernels for, and loading them.

Reference and CPU kernels are always built.  The GPU kernels (OpenMM's common compute layer) are built
for OpenCL always and for CUDA on request; each is loaded only where OpenMM itself has that platform.
"""
import os

import openmm

_PLUGINS = os.path.join(os.path.dirname(__file__), "lib", "plugins")

# (library, OpenMM platform) in load order: Reference kernels first, since they also register on CPU and
# the last registration wins.
_CPU_LIBRARIES = (("libOpenMMDemReference.so", "Reference"), ("libOpenMMDemCPU.so", "CPU"))
_GPU_LIBRARIES = (("libOpenMMDemOpenCL.so", "OpenCL"), ("libOpenMMDemCUDA.so", "CUDA"))

# Every platform name openmmdem can have kernels for, in the order the command line lists them.
ALL_KERNEL_PLATFORMS = ("CPU", "Reference", "OpenCL", "CUDA")
GPU_PLATFORMS = ("OpenCL", "CUDA")

KERNEL_PLATFORMS = []


def _openmm_platforms():
    return [openmm.Platform.getPlatform(i).getName() for i in range(openmm.Platform.getNumPlatforms())]


def load():
    """Load the kernel libraries that were built, for the platforms OpenMM has.

    Returns
    -------
    tuple of str
        The platforms that now have DemForce/DemIntegrator kernels, in load order.
    """
    present = _openmm_platforms()
    for name, platform in _CPU_LIBRARIES:
        path = os.path.join(_PLUGINS, name)
        if not os.path.exists(path):
            raise ImportError(f"openmmdem's compiled plugin is missing ({path}); reinstall with 'pip install .'")
        openmm.Platform.loadPluginLibrary(path)
        KERNEL_PLATFORMS.append(platform)
    for name, platform in _GPU_LIBRARIES:
        path = os.path.join(_PLUGINS, name)
        if platform in present and os.path.exists(path):
            openmm.Platform.loadPluginLibrary(path)
            KERNEL_PLATFORMS.append(platform)
    return tuple(KERNEL_PLATFORMS)
