// Registers the common DemForce and DemIntegrator kernels on OpenMM's CUDA platform.
#include "CommonDemKernelFactory.h"
#include "openmm/cuda/CudaPlatform.h"
#include "openmm/internal/windowsExport.h"

extern "C" OPENMM_EXPORT void registerPlatforms() {
}

extern "C" OPENMM_EXPORT void registerKernelFactories() {
    OpenMMDem::registerCommonDemKernelFactories<OpenMM::CudaPlatform::PlatformData>("CUDA");
}
