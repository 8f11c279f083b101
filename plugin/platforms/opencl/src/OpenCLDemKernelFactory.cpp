// Registers the common DemForce and DemIntegrator kernels on OpenMM's OpenCL platform.
#include "CommonDemKernels.h"
#include "openmm/OpenMMException.h"
#include "openmm/KernelFactory.h"
#include "openmm/internal/ContextImpl.h"
#include "openmm/internal/windowsExport.h"
#include "openmm/opencl/OpenCLPlatform.h"

using namespace OpenMMDem;
using namespace OpenMM;

namespace {
// OpenCLContext.h needs the OpenCL SDK's headers, which the openmm wheel does not ship; its only base
// class is ComputeContext (single, non-virtual inheritance), so the context pointer is the ComputeContext's.
ComputeContext& computeContext(ContextImpl& context) {
    OpenCLPlatform::PlatformData& data = *static_cast<OpenCLPlatform::PlatformData*>(context.getPlatformData());
    return *reinterpret_cast<ComputeContext*>(data.contexts[0]);
}

class OpenCLDemKernelFactory : public KernelFactory {
public:
    KernelImpl* createKernelImpl(std::string name, const Platform& platform, ContextImpl& context) const {
        ComputeContext& cc = computeContext(context);
        if (name == CalcDemForceKernel::Name())
            return new CommonCalcDemForceKernel(name, platform, cc);
        if (name == IntegrateDemStepKernel::Name())
            return new CommonIntegrateDemStepKernel(name, platform, cc, [&context](const System& system) {
                static_cast<OpenCLPlatform::PlatformData*>(context.getPlatformData())->initializeContexts(system);
            });
        throw OpenMMException("OpenCLDemKernelFactory: unknown kernel '" + name + "'");
    }
};

void registerOpenCLFactories() {
    for (int i = 0; i < Platform::getNumPlatforms(); i++) {
        Platform& platform = Platform::getPlatform(i);
        if (platform.getName() == "OpenCL") {
            OpenCLDemKernelFactory* factory = new OpenCLDemKernelFactory();
            platform.registerKernelFactory(CalcDemForceKernel::Name(), factory);
            platform.registerKernelFactory(IntegrateDemStepKernel::Name(), factory);
        }
    }
}
}

extern "C" OPENMM_EXPORT void registerPlatforms() {
}

extern "C" OPENMM_EXPORT void registerKernelFactories() {
    registerOpenCLFactories();
}
