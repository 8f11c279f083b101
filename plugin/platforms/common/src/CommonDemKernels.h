#ifndef OPENMMDEM_COMMONDEMKERNELS_H_
#define OPENMMDEM_COMMONDEMKERNELS_H_

// DemForce and DemIntegrator kernels on OpenMM's common compute layer (ComputeContext, ComputeArray),
// compiled once for each GPU platform library (OpenCL, CUDA).  The device code is
// kernels/demEngine.cc, with the contact laws of ContactLawSource.h pasted before it.
#include "openmmdem/DemKernels.h"
#include "DemEngine.h"
#include "openmm/common/ComputeArray.h"
#include "openmm/common/ComputeContext.h"
#include "openmm/common/ComputeKernel.h"
#include <functional>
#include <map>
#include <string>
#include <vector>

namespace OpenMMDem {

/**
 * The device state of one DemForce and its DemIntegrator: particles, pair list, contact history,
 * fixed-point force and torque sums, spins, and the kernels that use them.  The force kernel owns it;
 * the integrator kernel reaches it through the System's DemForce.
 *
 * Precision: positions are OpenMM's posq (+ posqCorrection in mixed precision: about 48 bits), every
 * velocity, spin, spring and contact quantity is double ("mixed"), forces and torques are summed in
 * 64-bit fixed point with a scale chosen from the stiffest law (deterministic, order-independent).
 */
class CommonDemEngine {
public:
    CommonDemEngine(OpenMM::ComputeContext& cc) : cc(cc) {}
    void initialize(const OpenMM::System& system, const DemForce& force);
    void updateParameters(const OpenMM::System& system, const DemForce& force);
    /** What one evaluation reads and where it writes; spins etc. may be null. */
    struct Inputs {
        OpenMM::ComputeArray* spins = nullptr;
        OpenMM::ComputeArray* dampingVelocities = nullptr;   // null: the Context's velocities
        OpenMM::ComputeArray* dampingSpins = nullptr;        // null: spins
        double historyDt = 0.0, guardDt = 0.0;
    };
    /**
     * Evaluate into (force, torque), which must be zero; rebuild the list first when stale is true (or the
     * device says so).  entry: the step-table entry of a step of DemIntegrator (its mesh angles); -1 for
     * any other evaluation (the meshes at the host engine's angles, table entry StepTableSize).
     */
    void evaluate(const Inputs& in, OpenMM::ComputeArray& force, OpenMM::ComputeArray& torque, bool stale,
                  const std::map<std::string, double>& parameters, int entry = -1, int nextEntry = -1);
    /** Read the status flags (one small download); reset them on the device when any is set. */
    const std::vector<int>& readStatus();
    /** Throw for an overflow flag (a fixed-point sum or a row of the pair list). */
    void reportOverflow(const std::vector<int>& status) const;
    /** Bind the kernels' arguments (once the platform has initialized its contexts). */
    void ensureArguments();
    bool argumentsBound = false;
    /** Check a state set from outside (see demInspect); compare it with (xKept, vKept) when asked. */
    void inspect(OpenMM::ComputeArray* spins, OpenMM::ComputeArray* xKept, OpenMM::ComputeArray* vKept, bool compare,
                 double threshold2);
    double sumEnergy();
    /** The Context's evaluation (getState): forces added to the Context's buffer. */
    double computeForContext(bool includeForces, bool includeEnergy, const std::map<std::string, double>& parameters);
    DemContactStatistics getStatistics() const;
    void getTorques(std::vector<OpenMM::Vec3>& torques) const;
    void writeCheckpoint(std::ostream& out) const;
    void readCheckpoint(std::istream& in);
    int numParticles = 0, maxNeighbors = 0, numBuckets = 0;
    double forceScale = 1.0, torqueScale = 1.0, skin = 0.0, cutoff = 0.0, maxRadius = 0.0;
    bool mixedPrecision = true, listsBuilt = false, anyFriction = false, wallVelocityAtContactPoint = false;
    // liquid bridges (as the CPU engine's): between particles, to the walls; how much further the pair list
    // reaches; wall slots are kept for the springs or the wall bridges
    bool anyBridge = false, anyWallBridge = false, keepWallHistory = false;
    double pairBridgeReach = 0.0;
    /** The pair list's cells and cutoff: the neighbour-list cutoff, + the largest rupture distance with bridges. */
    double listCellSize() const { return cutoff + pairBridgeReach; }
    std::string normalLawExpression;   // a user's normal law (setNormalLaw), empty for the built-in laws
    /** The statements of demCustomNormalLaw for the user's law, made by OpenMM's ExpressionUtilities. */
    std::string customNormalLawSource() const;
    long long neighborListBuilds = 0, meshLoadSteps = 0;
    // the Context's evaluations use the integrator's spins (set by it) and its step for the rolling guard
    OpenMM::ComputeArray* contextSpins = nullptr;
    double contextGuardDt = 0.0;
    OpenMM::ComputeContext& cc;
    DemEngine host;   // the CPU engine, for the checks and the contact laws of set-up only
    OpenMM::ComputeArray radius, mass, invInertia, maxTravel2, material, laws;
    OpenMM::ComputeArray neighbors[2], counts[2], springs[2];   // current list = index `current`
    int current = 0;
    OpenMM::ComputeArray xBuild, cellOf, cellCount, cellStart, cellFill, sorted;
    OpenMM::ComputeArray contextForce, contextTorque, rowEnergy, rowDissipation, rowContacts, rowMaxOverlap, status;
    OpenMM::ComputeArray rowBridgeWork, rowBridges, wallBridgeReach;   // bridges' work (capillary, viscous) and count per row
    OpenMM::ComputeArray lawFault;   // the inputs of the first contact at which a user's normal law gave NaN
    OpenMM::ComputeArray* lastTorque = nullptr;
    // triangle-mesh walls (kernels/demWalls.cc); springs of the committed contacts = index wallCurrent
    int numMeshes = 0, numTriangles = 0, wallCurrent = 0;
    double meshForceScale = 1.0, meshTorqueScale = 1.0;
    std::vector<double> elementsAngle, angleAtBuild;
    std::vector<char> elementsValid;
    mutable std::vector<OpenMM::Vec3> meshForceSum, meshTorqueSum;   // cached from meshLoadSum (syncMeshLoadSums)
    OpenMM::ComputeArray referenceElements, elements, triangleMesh, triangleVertices, edgeNeighbor, fanStart, fan;
    OpenMM::ComputeArray meshFrame, meshOmega, wallLaws, wallCandidates, wallCandidateCount, meshLoad, rowWall;
    OpenMM::ComputeArray wallA[2], wallB[2], wallCount[2];
    OpenMM::ComputeKernel wallKernel;
    std::vector<OpenMM::mm_double4> meshOmegaHost;
    /**
     * The square of the displacement since the list build that calls for a rebuild (the CPU engine's
     * criterion with the mesh nodes' travel); with nextStep, for the angles of the coming step (dt).
     * Negative: rebuild whatever the particles did.
     */
    double rebuildThreshold2(const std::map<std::string, double>& parameters, bool nextStep, double dt) const;
    void getMeshLoads(std::vector<OpenMM::Vec3>& forces, std::vector<OpenMM::Vec3>& torques) const;
    OpenMM::ComputeKernel cellsKernel, scanKernel, fillKernel, neighborsKernel, pairKernel, addKernel, inspectKernel;
    OpenMM::ComputeKernel firstKickKernel, secondKickKernel;
    std::vector<int> statusHost;

    // ---- steps on the device: the list rebuilds decided there, the loads on the meshes summed there, the
    // status read once every StepTableSize steps (see docs/gpu.md, "One step on the device")
    /**
     * Steps between two reads of the status (the host's only wait on the device in a run): the entries of
     * the step table (mesh angles of each step, written once for them), and the most steps the device runs
     * on, as no-ops, after a failed check before the host sees it.
     */
    static const int StepTableSize = 64;
    static const int StatusWords = 16;
    OpenMM::ComputeArray meshSteps, buildAngle, meshLoadSpare, meshLoadSum, stepThreshold;
    std::vector<OpenMM::mm_double4> meshStepsHost;
    std::vector<double> estimateHost;   // per mesh: the angle the last drift's threshold was made for
    int loadCurrent = 0, lastLoad = 0;  // the mesh-load buffer (meshLoad, meshLoadSpare) of the next / last evaluation
    bool loadsZero = true;              // loadBuffer(loadCurrent) is known to be zero
    /** What the DEM kernels asked of the device since the Context was made (DemContactStatistics). */
    struct Counters {
        long long steps = 0, launches = 0, clears = 0, uploads = 0, downloads = 0;
    };
    mutable Counters counters;
    void launch(OpenMM::ComputeKernel& kernel, int threads, int blockSize = -1);
    void clear(OpenMM::ArrayInterface& array);
    OpenMM::ComputeArray& loadBuffer(int k) { return k == 0 ? meshLoad : meshLoadSpare; }
    const OpenMM::ComputeArray& loadBuffer(int k) const { return k == 0 ? meshLoad : meshLoadSpare; }
    /** Table entry `entry` for the host engine's angles now; the coming drift's estimate a + omega dt. */
    void fillStepEntry(int entry, const std::map<std::string, double>& parameters, double dt);
    /** Upload entries [first, first + count) of the step table. */
    void uploadStepEntries(int first, int count);
    void updateMeshOmega(const std::map<std::string, double>& parameters);
    /** Launch the list rebuild (it returns at once on the device unless a rebuild is due). */
    void launchListBuild(bool force, int entry, int nextEntry);
    /** The step kernels' words of a status read: builds made, the mesh angles of the last build. */
    void absorbStatus(const std::vector<int>& s);
    /** meshForceSum and meshTorqueSum from the device's running sums. */
    void syncMeshLoadSums() const;
    void resetMeshLoadSums();
    bool anyTurn(int entry) const;
    // the triangles in the pair list's cells, for the wall candidates (demBinTriangles)
    OpenMM::ComputeArray triangleCount, triangleStart, triangleFill, triangleEntries, unbinnedTriangles, unbinnedList;
    int numTriangleBuckets = 64, numUnbinned = 0;
    double wallReach = 0.0;
    void binTriangles();
private:
    void setLaws(const DemForce& force);
    void bindArguments();
    void initializeMeshes();
    void initializeDeviceSteps();
};

/** Implemented by the GPU DemForce kernels: the integrator finds the engine through it. */
class CommonDemEngineOwner {
public:
    virtual CommonDemEngine& getCommonEngine() = 0;
protected:
    ~CommonDemEngineOwner() = default;
};

class CommonCalcDemForceKernel : public CalcDemForceKernel, public CommonDemEngineOwner {
public:
    CommonCalcDemForceKernel(std::string name, const OpenMM::Platform& platform, OpenMM::ComputeContext& cc)
        : CalcDemForceKernel(name, platform), engine(cc) {}
    void initialize(const OpenMM::System& system, const DemForce& force);
    double execute(OpenMM::ContextImpl& context, bool includeForces, bool includeEnergy);
    void copyParametersToContext(OpenMM::ContextImpl& context, const DemForce& force);
    DemContactStatistics getStatistics() const { return engine.getStatistics(); }
    void getTorques(std::vector<OpenMM::Vec3>& torques) const { engine.getTorques(torques); }
    bool computeContactForces(OpenMM::ContextImpl& context, std::vector<OpenMM::Vec3>& forces);
    void getMeshLoads(std::vector<OpenMM::Vec3>& forces, std::vector<OpenMM::Vec3>& torques) const {
        engine.getMeshLoads(forces, torques);
    }
    long long getMeshLoadSums(std::vector<OpenMM::Vec3>& forces, std::vector<OpenMM::Vec3>& torques) const {
        engine.syncMeshLoadSums();
        forces = engine.meshForceSum;
        torques = engine.meshTorqueSum;
        return engine.meshLoadSteps;
    }
    void resetMeshLoadSums() { engine.resetMeshLoadSums(); }
    CommonDemEngine& getCommonEngine() override { return engine; }
private:
    CommonDemEngine engine;
};

class CommonIntegrateDemStepKernel : public IntegrateDemStepKernel {
public:
    /** initializeContexts: the platform's PlatformData::initializeContexts (allocates posq, velm, ...). */
    CommonIntegrateDemStepKernel(std::string name, const OpenMM::Platform& platform, OpenMM::ComputeContext& cc,
                                 std::function<void(const OpenMM::System&)> initializeContexts)
        : IntegrateDemStepKernel(name, platform), cc(cc), initializeContexts(initializeContexts) {}
    void initialize(OpenMM::ContextImpl& context, const DemIntegrator& integrator);
    void execute(OpenMM::ContextImpl& context, const DemIntegrator& integrator, int steps);
    double computeKineticEnergy(OpenMM::ContextImpl& context, const DemIntegrator& integrator);
    double computeRotationalKineticEnergy(OpenMM::ContextImpl& context);
    void getAngularVelocities(std::vector<OpenMM::Vec3>& omega) const;
    void setAngularVelocities(const std::vector<OpenMM::Vec3>& omega);
    double getMeshAngle(int mesh) const;
    void setMeshAngle(int mesh, double angle);
    void invalidateForces() { maybeChanged = true; }
    void createCheckpoint(OpenMM::ContextImpl& context, std::ostream& stream) const;
    void loadCheckpoint(OpenMM::ContextImpl& context, std::istream& stream);
private:
    void setKickArguments(OpenMM::ComputeKernel& kernel, const DemIntegrator& integrator);
    void addStepTableArguments(OpenMM::ComputeKernel& kernel);
    /** The steps themselves, from a state whose forces are in (force, torque); stale: rebuild the list first. */
    void runSteps(OpenMM::ContextImpl& context, const DemIntegrator& integrator, int steps, bool stale);
    void throwForStatus(OpenMM::ContextImpl& context, const std::vector<int>& s, double dt);
    OpenMM::ComputeContext& cc;
    std::function<void(const OpenMM::System&)> initializeContexts;
    CommonDemEngine* engine = nullptr;
    OpenMM::ComputeArray spins, predictedV, predictedW, xKept, vKept, wKept, force, torque;
    std::vector<double> masses, inertia, radii;
    bool forcesValid = false, maybeChanged = false, outputsZero = false;
};

} // namespace OpenMMDem

#endif
