"""Builds the C++ plugin (CMake) and its SWIG module against the openmm wheel in the build environment,
and installs them inside the openmmdem package, next to the pure-Python modules."""
import importlib.util
import os
import shutil
import subprocess
import sys

from setuptools import Extension, setup
from setuptools.command.build_ext import build_ext

HERE = os.path.dirname(os.path.abspath(__file__))


def openmm_dir():
    spec = importlib.util.find_spec("openmm")
    if spec is None or spec.origin is None:
        raise RuntimeError("openmm is not installed in the build environment (pip installs it from pyproject.toml)")
    libs = os.path.join(os.path.dirname(os.path.dirname(spec.origin)), "OpenMM.libs")
    if not os.path.exists(os.path.join(libs, "include", "OpenMM.h")):
        raise RuntimeError(f"no OpenMM headers in {libs}: the openmm wheel there does not ship them")
    return libs


def tool(name):
    path = shutil.which(name, path=os.pathsep.join([os.path.dirname(sys.executable), os.environ.get("PATH", "")]))
    if path is None:
        raise RuntimeError(f"{name} not found: pip install {name}")
    return path


class CMakeBuild(build_ext):
    """Runs CMake instead of compiling the placeholder extension."""

    def build_extension(self, ext):
        package_dir = os.path.dirname(os.path.abspath(self.get_ext_fullpath(ext.name)))
        build_dir = os.path.abspath(os.path.join(self.build_temp, "cmake"))
        os.makedirs(build_dir, exist_ok=True)
        # pip builds in a fresh environment each time: a cache pointing at the last one must go.
        for stale in ("CMakeCache.txt", "CMakeFiles"):
            path = os.path.join(build_dir, stale)
            if os.path.isdir(path):
                shutil.rmtree(path)
            elif os.path.exists(path):
                os.remove(path)
        cmake = tool("cmake")
        subprocess.check_call([
            cmake, "-S", os.path.join(HERE, "plugin"), "-B", build_dir,
            f"-DOPENMM_DIR={openmm_dir()}", f"-DSWIG_EXECUTABLE={tool('swig')}",
            f"-DPython3_EXECUTABLE={sys.executable}", f"-DCMAKE_INSTALL_PREFIX={package_dir}",
            "-DCMAKE_BUILD_TYPE=Release",
            # The CUDA kernels only on request: they link OpenMM's CUDA platform (the openmm-cuda-13 wheel),
            # which pip's isolated build environment lacks: OPENMMDEM_CUDA=1 pip install . --no-build-isolation
            f"-DOPENMMDEM_CUDA={'ON' if os.environ.get('OPENMMDEM_CUDA', '0') not in ('', '0') else 'OFF'}",
        ])
        subprocess.check_call([cmake, "--build", build_dir, "-j", str(os.cpu_count() or 2)])
        subprocess.check_call([cmake, "--install", build_dir])
        if self.inplace or getattr(self, "editable_mode", False):
            # An editable install imports the sources: the compiled parts go there too.
            subprocess.check_call([cmake, "--install", build_dir, "--prefix", os.path.join(HERE, "python", "openmmdem")])


setup(
    ext_modules=[Extension("openmmdem._plugin", sources=[])],
    cmdclass={"build_ext": CMakeBuild},
)
