#ifndef OPENMMDEM_DEMKERNELS_H_
#define OPENMMDEM_DEMKERNELS_H_

#include "openmmdem/DemForce.h"
#include "openmmdem/DemIntegrator.h"
#include "openmm/KernelImpl.h"
#include "openmm/System.h"
#include "openmm/Platform.h"
#include <iosfwd>
#include <string>
#include <vector>

namespace OpenMMDem {

/** Evaluates a DemForce. */
class CalcDemForceKernel : public OpenMM::KernelImpl {
public:
    static std::string Name() { return "CalcDemForce"; }
    CalcDemForceKernel(std::string name, const OpenMM::Platform& platform) : OpenMM::KernelImpl(name, platform) {}
    virtual void initialize(const OpenMM::System& system, const DemForce& force) = 0;
    virtual double execute(OpenMM::ContextImpl& context, bool includeForces, bool includeEnergy) = 0;
    /** Copy the materials' and pairs' values of `force` to the Context (DemForce::updateParametersInContext). */
    virtual void copyParametersToContext(OpenMM::ContextImpl& context, const DemForce& force) = 0;
    virtual DemContactStatistics getStatistics() const = 0;
    virtual void getTorques(std::vector<OpenMM::Vec3>& torques) const = 0;
    /**
     * Evaluate the current state and give this force's forces in double precision, where the platform's
     * own force array cannot hold them (the GPU platforms); false: read them from the Context instead.
     */
    virtual bool computeContactForces(OpenMM::ContextImpl& context, std::vector<OpenMM::Vec3>& forces) { return false; }
    /** The loads on the meshes of the last evaluation (see DemForce::getMeshLoads). */
    virtual void getMeshLoads(std::vector<OpenMM::Vec3>& forces, std::vector<OpenMM::Vec3>& torques) const = 0;
    /** Their sums over the committed steps since the last reset; returns the number of steps. */
    virtual long long getMeshLoadSums(std::vector<OpenMM::Vec3>& forces, std::vector<OpenMM::Vec3>& torques) const = 0;
    virtual void resetMeshLoadSums() = 0;
};

/** Takes one step of a DemIntegrator. */
class IntegrateDemStepKernel : public OpenMM::KernelImpl {
public:
    static std::string Name() { return "IntegrateDemStep"; }
    IntegrateDemStepKernel(std::string name, const OpenMM::Platform& platform) : OpenMM::KernelImpl(name, platform) {}
    virtual void initialize(OpenMM::ContextImpl& context, const DemIntegrator& integrator) = 0;
    /** Take `steps` steps (one call, so that consecutive steps can share passes over the particles). */
    virtual void execute(OpenMM::ContextImpl& context, const DemIntegrator& integrator, int steps) = 0;
    virtual double computeKineticEnergy(OpenMM::ContextImpl& context, const DemIntegrator& integrator) = 0;
    virtual double computeRotationalKineticEnergy(OpenMM::ContextImpl& context) = 0;
    virtual void getAngularVelocities(std::vector<OpenMM::Vec3>& omega) const = 0;
    virtual void setAngularVelocities(const std::vector<OpenMM::Vec3>& omega) = 0;
    virtual double getMeshAngle(int mesh) const = 0;
    virtual void setMeshAngle(int mesh, double angle) = 0;
    /** The Context's positions, velocities or parameters were changed from outside: drop cached forces. */
    virtual void invalidateForces() = 0;
    virtual void createCheckpoint(OpenMM::ContextImpl& context, std::ostream& stream) const = 0;
    virtual void loadCheckpoint(OpenMM::ContextImpl& context, std::istream& stream) = 0;
};

} // namespace OpenMMDem

#endif
