#include "ReferenceDemKernels.h"
#include "openmm/OpenMMException.h"
#include "openmm/internal/ContextImpl.h"
#include "openmm/internal/windowsExport.h"
#include "openmm/KernelFactory.h"
#include "openmm/reference/ReferencePlatform.h"

using namespace OpenMMDem;
using namespace OpenMM;

namespace {
class ReferenceDemKernelFactory : public KernelFactory {
public:
    KernelImpl* createKernelImpl(std::string name, const Platform& platform, ContextImpl& context) const {
        if (name == CalcDemForceKernel::Name())
            return new ReferenceCalcDemForceKernel(name, platform);
        if (name == IntegrateDemStepKernel::Name())
            return new ReferenceIntegrateDemStepKernel(name, platform);
        throw OpenMMException("ReferenceDemKernelFactory: unknown kernel '" + name + "'");
    }
};
}

extern "C" OPENMM_EXPORT void registerPlatforms() {
}

// The work is in a static function: both DemForce platform libraries export registerKernelFactories,
// and a call to that name could bind to the other library's copy (ELF symbol interposition).
static void registerReferenceFactories() {
    // The CPU platform derives from ReferencePlatform and keeps its state in the same PlatformData, so
    // these kernels serve it too until it has kernels of its own (loaded after this library: the last
    // registration wins).
    for (int i = 0; i < Platform::getNumPlatforms(); i++) {
        Platform& platform = Platform::getPlatform(i);
        if (dynamic_cast<ReferencePlatform*>(&platform) != nullptr) {
            ReferenceDemKernelFactory* factory = new ReferenceDemKernelFactory();
            platform.registerKernelFactory(CalcDemForceKernel::Name(), factory);
            platform.registerKernelFactory(IntegrateDemStepKernel::Name(), factory);
        }
    }
}

extern "C" OPENMM_EXPORT void registerKernelFactories() {
    registerReferenceFactories();
}

extern "C" OPENMM_EXPORT void registerDemReferenceKernelFactories() {
    registerReferenceFactories();
}
