#include "openmmdem/internal/DemForceImpl.h"
#include "openmmdem/DemIntegrator.h"
#include "openmmdem/DemKernels.h"
#include "openmm/OpenMMException.h"
#include "openmm/internal/ContextImpl.h"
#include <cmath>

using namespace OpenMMDem;
using namespace OpenMM;

void DemForceImpl::initialize(ContextImpl& context) {
    const System& system = context.getSystem();
    if (owner.getNumParticles() != system.getNumParticles())
        throw OpenMMException("DemForce has " + std::to_string(owner.getNumParticles()) +
                              " particles but the System has " + std::to_string(system.getNumParticles()));
    if (dynamic_cast<DemIntegrator*>(&context.getIntegrator()) == nullptr)
        throw OpenMMException("DemForce needs a DemIntegrator in the same Context: contact history and "
                              "rotations advance only from it");
    for (int i = 0; i < system.getNumParticles(); i++)
        // mass 0 is OpenMM's fixed particle: it takes forces but never moves
        if (!(system.getParticleMass(i) >= 0.0) || !std::isfinite(system.getParticleMass(i)))
            throw OpenMMException("DemForce: particle " + std::to_string(i) + " has mass " +
                                  std::to_string(system.getParticleMass(i)) + "; a granule needs a positive mass "
                                  "(or 0: a fixed particle)");
    kernel = context.getPlatform().createKernel(CalcDemForceKernel::Name(), context);
    kernel.getAs<CalcDemForceKernel>().initialize(system, owner);
}

double DemForceImpl::calcForcesAndEnergy(ContextImpl& context, bool includeForces, bool includeEnergy, int groups) {
    if ((groups & (1 << owner.getForceGroup())) != 0)
        return kernel.getAs<CalcDemForceKernel>().execute(context, includeForces, includeEnergy);
    return 0.0;
}

std::map<std::string, double> DemForceImpl::getDefaultParameters() {
    std::map<std::string, double> parameters;
    for (int m = 0; m < owner.getNumMeshes(); m++)
        if (owner.getMeshIsRotating(m)) {
            Vec3 origin, axis;
            double rpm;
            owner.getMeshRotation(m, origin, axis, rpm);
            parameters[DemForce::getMeshRpmParameterName(m)] = rpm;
        }
    return parameters;
}

void DemForceImpl::updateParametersInContext(ContextImpl& context) {
    kernel.getAs<CalcDemForceKernel>().copyParametersToContext(context, owner);
    context.systemChanged();
}

std::vector<std::string> DemForceImpl::getKernelNames() {
    return {CalcDemForceKernel::Name()};
}
