// Registers the common DemForce and DemIntegrator kernels on OpenMM's OpenCL platform.
#include "CommonDemKernelFactory.h"
#include "openmm/internal/windowsExport.h"
#include "openmm/opencl/OpenCLPlatform.h"

extern "C" OPENMM_EXPORT void registerPlatforms() {
}

extern "C" OPENMM_EXPORT void registerKernelFactories() {
    OpenMMDem::registerCommonDemKernelFactories<OpenMM::OpenCLPlatform::PlatformData>("OpenCL");
}
