#include "CpuDemKernels.h"
#include "openmm/OpenMMException.h"
#include "openmm/internal/windowsExport.h"
#include "openmm/KernelFactory.h"

using namespace OpenMMDem;
using namespace OpenMM;

namespace {
class CpuDemKernelFactory : public KernelFactory {
public:
    KernelImpl* createKernelImpl(std::string name, const Platform& platform, ContextImpl& context) const {
        if (name == CalcDemForceKernel::Name())
            return new CpuCalcDemForceKernel(name, platform);
        if (name == IntegrateDemStepKernel::Name())
            return new CpuIntegrateDemStepKernel(name, platform);
        throw OpenMMException("CpuDemKernelFactory: unknown kernel '" + name + "'");
    }
};
}

extern "C" OPENMM_EXPORT void registerPlatforms() {
}

// The work is in a static function: both DemForce platform libraries export registerKernelFactories,
// and a call to that name could bind to the other library's copy (ELF symbol interposition).
static void registerCpuFactories() {
    // Only the platform named "CPU" (the Reference library registers on every ReferencePlatform, CPU
    // included; this library is loaded after it, and the last registration wins).
    for (int i = 0; i < Platform::getNumPlatforms(); i++) {
        Platform& platform = Platform::getPlatform(i);
        if (platform.getName() == "CPU") {
            CpuDemKernelFactory* factory = new CpuDemKernelFactory();
            platform.registerKernelFactory(CalcDemForceKernel::Name(), factory);
            platform.registerKernelFactory(IntegrateDemStepKernel::Name(), factory);
        }
    }
}

extern "C" OPENMM_EXPORT void registerKernelFactories() {
    registerCpuFactories();
}

extern "C" OPENMM_EXPORT void registerDemCpuKernelFactories() {
    registerCpuFactories();
}
