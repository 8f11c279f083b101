#include "CpuDemKernels.h"
#include "openmm/cpu/CpuPlatform.h"
#include "openmm/internal/ContextImpl.h"

using namespace OpenMMDem;
using namespace OpenMM;

double CpuCalcDemForceKernel::execute(ContextImpl& context, bool includeForces, bool includeEnergy) {
    ThreadPool* threads = &CpuPlatform::getPlatformData(context).threads;
    if (getEngine().getThreadPool() != threads)
        getEngine().setThreadPool(threads);
    return ReferenceCalcDemForceKernel::execute(context, includeForces, includeEnergy);
}

void CpuIntegrateDemStepKernel::initialize(ContextImpl& context, const DemIntegrator& integrator) {
    ReferenceIntegrateDemStepKernel::initialize(context, integrator);
    threads = &CpuPlatform::getPlatformData(context).threads;
    // The integrator may evaluate the engine itself (a System with no other force): give it the threads now.
    if (getEngine() != nullptr)
        getEngine()->setThreadPool(threads);
}
