#ifndef OPENMMDEM_REFERENCEDEMKERNELS_H_
#define OPENMMDEM_REFERENCEDEMKERNELS_H_

#include "openmmdem/DemKernels.h"
#include "DemEngine.h"

namespace OpenMMDem {

class ReferenceCalcDemForceKernel : public CalcDemForceKernel, public DemEngineOwner {
public:
    ReferenceCalcDemForceKernel(std::string name, const OpenMM::Platform& platform) : CalcDemForceKernel(name, platform) {}
    void initialize(const OpenMM::System& system, const DemForce& force);
    double execute(OpenMM::ContextImpl& context, bool includeForces, bool includeEnergy);
    void copyParametersToContext(OpenMM::ContextImpl& context, const DemForce& force);
    DemContactStatistics getStatistics() const { return engine.getStatistics(); }
    void getTorques(std::vector<OpenMM::Vec3>& torques) const { torques = engine.getTorques(); }
    void getMeshLoads(std::vector<OpenMM::Vec3>& forces, std::vector<OpenMM::Vec3>& torques) const {
        forces = engine.getMeshForces();
        torques = engine.getMeshTorques();
    }
    long long getMeshLoadSums(std::vector<OpenMM::Vec3>& forces, std::vector<OpenMM::Vec3>& torques) const {
        forces = engine.getMeshForceSums();
        torques = engine.getMeshTorqueSums();
        return engine.getMeshLoadSteps();
    }
    void resetMeshLoadSums() { engine.resetMeshLoadSums(); }
    DemEngine& getEngine() override { return engine; }
private:
    DemEngine engine;
    std::vector<OpenMM::Vec3> scratchForces;
};

class ReferenceIntegrateDemStepKernel : public IntegrateDemStepKernel {
public:
    ReferenceIntegrateDemStepKernel(std::string name, const OpenMM::Platform& platform) : IntegrateDemStepKernel(name, platform) {}
    void initialize(OpenMM::ContextImpl& context, const DemIntegrator& integrator);
    void execute(OpenMM::ContextImpl& context, const DemIntegrator& integrator, int steps);
    double computeKineticEnergy(OpenMM::ContextImpl& context, const DemIntegrator& integrator);
    double computeRotationalKineticEnergy(OpenMM::ContextImpl& context);
    void getAngularVelocities(std::vector<OpenMM::Vec3>& omega) const { omega = spins; }
    void setAngularVelocities(const std::vector<OpenMM::Vec3>& omega);
    double getMeshAngle(int mesh) const;
    void setMeshAngle(int mesh, double angle);
    void invalidateForces() { maybeChanged = true; }
    void createCheckpoint(OpenMM::ContextImpl& context, std::ostream& stream) const;
    void loadCheckpoint(OpenMM::ContextImpl& context, std::istream& stream);
protected:
    /** The engine of the System's DemForce, or null when it has none. */
    DemEngine* getEngine() const { return engine; }
private:
    /** Is the DemForce the System's only force, evaluated by the integrator itself? */
    bool evaluatesDirectly(const DemIntegrator& integrator) const;
    /** Fill cachedForces and cachedTorques. */
    void evaluateForces(OpenMM::ContextImpl& context, const DemIntegrator& integrator, const DemEvaluationInputs& inputs);
    /** The inputs of evaluations outside a step (the Context's), for step size dt. */
    DemEvaluationInputs contextInputs(double dt) const;
    DemEngine* engine = nullptr;
    int onlyForceGroup = -1;   // the DemForce's group when it is the System's only force, else -1
    std::vector<double> inverseMass, inverseInertia, masses, maxStepTravel2;
    std::vector<double> gravityScale;   // 0 for the fixed particles (mass 0), 1 for the others
    std::vector<int> fixedParticles;
    std::vector<OpenMM::Vec3> spins, cachedForces, cachedTorques, predictedVelocities, predictedSpins;
    // The forces of the end of the last step serve the next one unless the state was changed from
    // outside.  OpenMM reports every change (including loading a checkpoint, which restores the same
    // state), so a reported change is checked against the state the forces belong to.  With the spins,
    // that state is also what a step of a multi-step call goes back to when its end fails a check (the
    // next step's first half kick has been taken by then).
    std::vector<OpenMM::Vec3> cachedPositions, cachedVelocities, cachedSpins;
    std::map<std::string, double> cachedParameters;
    bool forcesValid = false, maybeChanged = false;
    std::vector<double> driftSpeed2;   // per thread: the largest |v|^2 of a drift
    // Row order (DemEngine::rowParticles) for the steps of one call when the integrator evaluates the
    // DemForce itself: the state, forces, kept copies and per-particle constants of the kick, gathered at
    // the call's start and written back at its end (the engine permutes the state at a list rebuild).
    struct RowArrays {
        std::vector<OpenMM::Vec3> x, v, w, vPredicted, wPredicted, force, torque, xKept, vKept, wKept;
        std::vector<double> inverseMass, inverseInertia, gravityScale, maxStepTravel2;
        long long version = -1;   // the engine's row order these constants were gathered for
    } rows;
    void gatherRowConstants();
};

} // namespace OpenMMDem

#endif
