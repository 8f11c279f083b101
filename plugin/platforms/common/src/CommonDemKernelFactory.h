#ifndef OPENMMDEM_COMMONDEMKERNELFACTORY_H_
#define OPENMMDEM_COMMONDEMKERNELFACTORY_H_

// The kernel factory of the common DemForce and DemIntegrator kernels, for any GPU platform whose
// PlatformData holds its contexts (OpenCL, CUDA): each platform's library registers it under its name.
#include "CommonDemKernels.h"
#include "openmm/KernelFactory.h"
#include "openmm/OpenMMException.h"
#include "openmm/Platform.h"
#include "openmm/internal/ContextImpl.h"
#include <string>

namespace OpenMMDem {

/**
 * PlatformData: OpenCLPlatform::PlatformData or CudaPlatform::PlatformData.  Their contexts
 * (OpenCLContext, CudaContext) are not included here: their headers need the OpenCL SDK or the CUDA
 * toolkit, which the openmm wheels do not ship.  Each has ComputeContext as its only base class (single,
 * non-virtual inheritance), so a context pointer is its ComputeContext's.
 */
template <class PlatformData>
class CommonDemKernelFactory : public OpenMM::KernelFactory {
public:
    OpenMM::KernelImpl* createKernelImpl(std::string name, const OpenMM::Platform& platform, OpenMM::ContextImpl& context) const {
        PlatformData& data = *static_cast<PlatformData*>(context.getPlatformData());
        OpenMM::ComputeContext& cc = *reinterpret_cast<OpenMM::ComputeContext*>(data.contexts[0]);
        if (name == CalcDemForceKernel::Name())
            return new CommonCalcDemForceKernel(name, platform, cc);
        if (name == IntegrateDemStepKernel::Name())
            return new CommonIntegrateDemStepKernel(name, platform, cc, [&context](const OpenMM::System& system) {
                static_cast<PlatformData*>(context.getPlatformData())->initializeContexts(system);
            });
        throw OpenMM::OpenMMException("DemForce kernels: unknown kernel '" + name + "' on the " + platform.getName() + " platform");
    }
};

/** Register the common kernels on the platform named platformName (where OpenMM has it). */
template <class PlatformData>
void registerCommonDemKernelFactories(const std::string& platformName) {
    for (int i = 0; i < OpenMM::Platform::getNumPlatforms(); i++) {
        OpenMM::Platform& platform = OpenMM::Platform::getPlatform(i);
        if (platform.getName() == platformName) {
            CommonDemKernelFactory<PlatformData>* factory = new CommonDemKernelFactory<PlatformData>();
            platform.registerKernelFactory(CalcDemForceKernel::Name(), factory);
            platform.registerKernelFactory(IntegrateDemStepKernel::Name(), factory);
        }
    }
}

} // namespace OpenMMDem

#endif
