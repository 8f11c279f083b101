#include "CpuDemKernels.h"
#include "openmm/cpu/CpuPlatform.h"
#include "openmm/internal/ContextImpl.h"

using namespace OpenMMDem;
using namespace OpenMM;

namespace {
/** The CPU platform's Threads property, as its thread pool holds it. */
int cpuThreads(ContextImpl& context) {
    return CpuPlatform::getPlatformData(context).threads.getNumThreads();
}
}

double CpuCalcDemForceKernel::execute(ContextImpl& context, bool includeForces, bool includeEnergy) {
    int threads = cpuThreads(context);
    if (getEngine().threadCount() != threads)
        getEngine().setThreadCount(threads);
    return ReferenceCalcDemForceKernel::execute(context, includeForces, includeEnergy);
}

void CpuIntegrateDemStepKernel::initialize(ContextImpl& context, const DemIntegrator& integrator) {
    ReferenceIntegrateDemStepKernel::initialize(context, integrator);
    // The integrator's loops run on the engine's threads, which may be evaluated by the integrator alone
    // (a System with no other force): give the engine its threads now.
    if (getEngine() != nullptr)
        getEngine()->setThreadCount(cpuThreads(context));
}
