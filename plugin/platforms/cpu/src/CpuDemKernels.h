#ifndef OPENMMDEM_CPUDEMKERNELS_H_
#define OPENMMDEM_CPUDEMKERNELS_H_

#include "ReferenceDemKernels.h"

namespace OpenMMDem {

/**
 * The CPU platform's DemForce kernel: the same double-precision engine as the Reference kernel (one
 * implementation of every contact law and of the wall geometry), run on as many threads as the CPU
 * platform's Threads property asks for (DemThreads).  It derives from the Reference kernel so that either integrator kernel finds
 * the engine through the same interface.
 */
class CpuCalcDemForceKernel : public ReferenceCalcDemForceKernel {
public:
    CpuCalcDemForceKernel(std::string name, const OpenMM::Platform& platform) : ReferenceCalcDemForceKernel(name, platform) {}
    double execute(OpenMM::ContextImpl& context, bool includeForces, bool includeEnergy);
};

/** The CPU platform's DemIntegrator kernel: the Reference step with its per-particle loops on the engine's threads. */
class CpuIntegrateDemStepKernel : public ReferenceIntegrateDemStepKernel {
public:
    CpuIntegrateDemStepKernel(std::string name, const OpenMM::Platform& platform) : ReferenceIntegrateDemStepKernel(name, platform) {}
    void initialize(OpenMM::ContextImpl& context, const DemIntegrator& integrator);
};

} // namespace OpenMMDem

#endif
