#ifndef OPENMMDEM_DEMFORCEIMPL_H_
#define OPENMMDEM_DEMFORCEIMPL_H_

#include "openmmdem/DemForce.h"
#include "openmm/internal/ForceImpl.h"
#include "openmm/Kernel.h"
#include <map>
#include <string>
#include <vector>

namespace OpenMMDem {

class DemForceImpl : public OpenMM::ForceImpl {
public:
    explicit DemForceImpl(const DemForce& owner) : owner(owner) {}
    void initialize(OpenMM::ContextImpl& context);
    const DemForce& getOwner() const { return owner; }
    void updateContextState(OpenMM::ContextImpl& context) {}
    double calcForcesAndEnergy(OpenMM::ContextImpl& context, bool includeForces, bool includeEnergy, int groups);
    std::map<std::string, double> getDefaultParameters();
    std::vector<std::string> getKernelNames();
    void updateParametersInContext(OpenMM::ContextImpl& context);
    OpenMM::Kernel& getKernel() { return kernel; }
private:
    const DemForce& owner;
    OpenMM::Kernel kernel;
};

} // namespace OpenMMDem

#endif
