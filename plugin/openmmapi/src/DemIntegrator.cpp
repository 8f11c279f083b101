#include "openmmdem/DemIntegrator.h"
#include "openmmdem/DemKernels.h"
#include "openmm/OpenMMException.h"
#include "openmm/internal/ContextImpl.h"
#include <cmath>
#include <string>

using namespace OpenMMDem;
using namespace OpenMM;

DemIntegrator::DemIntegrator(double stepSize, const Vec3& gravity) : gravity(gravity), dampingScheme(DampingPredicted) {
    if (!(stepSize > 0.0) || !std::isfinite(stepSize))
        throw OpenMMException("DemIntegrator: step size must be positive and finite, got " + std::to_string(stepSize));
    setStepSize(stepSize);
    setConstraintTolerance(1e-5);
}

void DemIntegrator::initialize(ContextImpl& contextRef) {
    if (owner != nullptr && &contextRef.getOwner() != owner)
        throw OpenMMException("This Integrator is already bound to a context");
    if (contextRef.getSystem().getNumConstraints() > 0)
        throw OpenMMException("DemIntegrator does not support constraints");
    context = &contextRef;
    owner = &contextRef.getOwner();
    kernel = context->getPlatform().createKernel(IntegrateDemStepKernel::Name(), contextRef);
    kernel.getAs<IntegrateDemStepKernel>().initialize(contextRef, *this);
    bound = true;
}

void DemIntegrator::cleanup() {
    bound = false;
    kernel = Kernel();
}

std::vector<std::string> DemIntegrator::getKernelNames() {
    return {IntegrateDemStepKernel::Name()};
}

void DemIntegrator::stateChanged(State::DataType changed) {
    if (bound)
        kernel.getAs<IntegrateDemStepKernel>().invalidateForces();
}

void DemIntegrator::requireContext() const {
    if (!bound)
        throw OpenMMException("DemIntegrator: this call needs the integrator to be bound to a Context");
}

double DemIntegrator::computeKineticEnergy() {
    return kernel.getAs<IntegrateDemStepKernel>().computeKineticEnergy(*context, *this);
}

double DemIntegrator::computeRotationalKineticEnergy() {
    requireContext();
    return kernel.getAs<IntegrateDemStepKernel>().computeRotationalKineticEnergy(*context);
}

void DemIntegrator::step(int steps) {
    requireContext();
    if (steps < 0)
        throw OpenMMException("DemIntegrator: the number of steps must not be negative");
    kernel.getAs<IntegrateDemStepKernel>().execute(*context, *this, steps);
}

std::vector<Vec3> DemIntegrator::getAngularVelocities() const {
    requireContext();
    std::vector<Vec3> omega;
    kernel.getAs<const IntegrateDemStepKernel>().getAngularVelocities(omega);
    return omega;
}

void DemIntegrator::setAngularVelocities(const std::vector<Vec3>& omega) {
    requireContext();
    if ((int) omega.size() != context->getSystem().getNumParticles())
        throw OpenMMException("DemIntegrator: expected " + std::to_string(context->getSystem().getNumParticles()) +
                              " angular velocities, got " + std::to_string(omega.size()));
    for (size_t i = 0; i < omega.size(); i++)
        if (!std::isfinite(omega[i].dot(omega[i])))
            throw OpenMMException("DemIntegrator: angular velocity of particle " + std::to_string(i) + " is not finite");
    kernel.getAs<IntegrateDemStepKernel>().setAngularVelocities(omega);
}

double DemIntegrator::getMeshAngle(int mesh) const {
    requireContext();
    return kernel.getAs<const IntegrateDemStepKernel>().getMeshAngle(mesh);
}

void DemIntegrator::setMeshAngle(int mesh, double angle) {
    requireContext();
    if (!std::isfinite(angle))
        throw OpenMMException("DemIntegrator: mesh angle must be finite");
    kernel.getAs<IntegrateDemStepKernel>().setMeshAngle(mesh, angle);
}

void DemIntegrator::createCheckpoint(std::ostream& stream) const {
    kernel.getAs<const IntegrateDemStepKernel>().createCheckpoint(*context, stream);
}

void DemIntegrator::loadCheckpoint(std::istream& stream) {
    kernel.getAs<IntegrateDemStepKernel>().loadCheckpoint(*context, stream);
}
