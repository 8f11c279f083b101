#ifndef OPENMMDEM_DEMENGINE_H_
#define OPENMMDEM_DEMENGINE_H_

#include "CellGrid.h"
#include "openmmdem/internal/NormalLawProgram.h"
#include "openmmdem/DemForce.h"
#include "openmmdem/internal/ContactLaws.h"
#include "openmmdem/internal/TriangleGeometry.h"
#include "openmm/System.h"
#include "DemThreads.h"
#include <cstdint>
#include <iosfwd>
#include <map>
#include <memory>
#include <string>
#include <utility>
#include <vector>

namespace OpenMMDem {

/**
 * What one evaluation needs beyond the Context's positions, velocities and parameters, handed to it in
 * one piece (OpenMM units).  The integrator fills one for each step's own evaluation; the evaluations
 * the Context asks for (getState, or a step's evaluation through Context::calcForcesAndEnergy) use the
 * engine's context inputs (DemEngine::setContextInputs, ScopedContextInputs).
 */
struct DemEvaluationInputs {
    const std::vector<OpenMM::Vec3>* spins = nullptr;              // angular velocities, rad/ps; null: none
    const std::vector<OpenMM::Vec3>* dampingVelocities = nullptr;  // fed to the dashpots; null: the Context's velocities
    const std::vector<OpenMM::Vec3>* dampingSpins = nullptr;       // fed to the dashpots; null: spins
    double historyDt = 0.0;  // > 0 only for a step's own evaluation: the springs advance over it (then commitHistory)
    double guardDt = 0.0;    // the step the rolling-friction guard assumes (0: no guard)
};

/**
 * The per-particle state of a caller that keeps it in the engine's row order (DemEngine::rowParticles)
 * for a whole run of steps, handed to DemEngine::computeRows (OpenMM units).  x, v, w, vDamp and wDamp
 * are the caller's own arrays of numParticles entries: when the neighbour lists are rebuilt the engine
 * renumbers the rows and permutes these arrays to the new order itself (each distinct array once; a
 * damping array may alias its history array, w and wDamp may be null).  f and q receive the forces and
 * torques (set, not added to).
 */
struct DemRowState {
    OpenMM::Vec3 *x = nullptr, *v = nullptr, *w = nullptr, *vDamp = nullptr, *wDamp = nullptr;
    OpenMM::Vec3 *f = nullptr, *q = nullptr;
    // An upper bound on how far any particle moved since the last computeRows with this caller (the engine
    // adds the round-off of the positions), or negative when unknown (the first evaluation of a call, or positions
    // set since): while the bounds summed since the lists' builds show that no particle can have come near
    // their skins, the engine skips measuring the displacements (DemEngine::travelBoundsSayStill).
    double travelBound = -1.0;
};

/**
 * The double-precision contact engine behind the Reference and CPU kernels: neighbour lists, contact
 * history, triangle walls and mesh motion.  The force kernel evaluates it; the integrator kernel
 * feeds it the spins and dashpot velocities, advances the meshes and commits the history.
 *
 * The pair list is built from a dense cell grid (CellGrid) with a skin, and rebuilt only when a particle or
 * a mesh node may have crossed it.  Its rows (one per particle, holding the neighbours j > i) go in cell
 * order and the positions are gathered along them at each evaluation, so the pair loop walks through
 * space and through memory together, however the particles are numbered.  Tangential springs are kept
 * per list entry and carried over at rebuilds.
 *
 * On one thread (the Reference platform, the oracle) everything runs on the calling thread in a fixed
 * order.  With threads (the CPU platform's Threads, setThreadCount, run by DemThreads) the list build,
 * the pair loop and the wall loop run in parallel over blocks of rows or particles dealt to the threads
 * in turn: pair forces of threads t > 0 go to per-thread buffers that are added in thread order, every
 * particle's wall contacts and history are written by one thread only, and statistics are reduced in
 * thread order.  Results then differ from the serial ones by the order of floating-point sums only, and
 * repeat bit for bit for a given number of threads.
 *
 * The engine's parts are in the files named after what they own: DemEngine.cpp (set-up, threads, the
 * evaluation's phases, the rebuild as a whole, the history commit, the profile), DemMeshes.cpp (mesh
 * topology and motion), DemPairList.cpp (the pair neighbour list), DemPairContacts.cpp (the pair loop),
 * DemWallContacts.cpp (wall candidates, wall contacts and the wall springs' slots) and DemCheckpoint.cpp.
 *
 * Setting the environment variable OPENMMDEM_PROFILE to a file name makes the engine time its parts
 * (neighbour lists, pair contacts, wall contacts, whole evaluations; the first evaluation apart) and append
 * one line of JSON with the totals to that file when it is destroyed; examples/benchmark.py reads it.
 */
class DemEngine {
public:
    DemEngine() = default;
    DemEngine(const DemEngine&) = delete;
    DemEngine& operator=(const DemEngine&) = delete;
    ~DemEngine();
    void initialize(const OpenMM::System& system, const DemForce& force);
    /** Take the materials' and pairs' values of `force` (DemForce::updateParametersInContext); an error names anything else that changed. */
    void updateParameters(const OpenMM::System& system, const DemForce& force);
    /** Run on this many threads (1: serially, on the calling thread); results do not depend on the number beyond round-off. */
    void setThreadCount(int threads);
    int threadCount() const;
    /** The engine's threads, for the integrator's loops; null when it runs serially. */
    DemThreads* getThreads() const { return pool; }
    /**
     * Add contact forces to `forces` (set them, with clearForces) and the torques to `torquesOut` (the
     * engine's own array when null; set them, with clearTorques), and return the energy.  getTorques() then
     * gives the torques of this evaluation.  The integrator passes its own arrays, already zero when it has
     * cleared them itself, so that nothing is copied or cleared twice.
     */
    double compute(const std::vector<OpenMM::Vec3>& positions, const std::vector<OpenMM::Vec3>& velocities,
                   std::vector<OpenMM::Vec3>& forces, const std::map<std::string, double>& parameters,
                   const DemEvaluationInputs& inputs, bool clearForces = false,
                   std::vector<OpenMM::Vec3>* torquesOut = nullptr, bool clearTorques = true);
    /**
     * The same evaluation as compute (clearing the forces and torques), on state kept in row order by the
     * caller (DemRowState): nothing is gathered or scattered, and a rebuild of the lists permutes the
     * caller's arrays.  Only once the lists exist (hasRows).  `torques` (particle order) is what
     * getTorques() reports; the caller fills it from rows.q when it leaves row order.
     */
    double computeRows(const DemRowState& rows, const std::map<std::string, double>& parameters,
                       const DemEvaluationInputs& inputs, std::vector<OpenMM::Vec3>* torques);
    /** Whether the lists, and so the row order, exist (after the first evaluation or a checkpoint with lists). */
    bool hasRows() const { return listsBuilt; }
    /** The particle of each row; changes (with rowOrderVersion) only at a rebuild of the lists. */
    const std::vector<int>& rowParticles() const { return pairRowParticle; }
    /** Counts the changes of the row order: compare it after computeRows to know when rowParticles changed. */
    long long rowOrderVersion() const { return rowVersion; }
    /** The inputs of the evaluations the Context asks for (the DemForce kernel's execute). */
    void setContextInputs(const DemEvaluationInputs& inputs) { contextInputs = inputs; }
    const DemEvaluationInputs& getContextInputs() const { return contextInputs; }
    /**
     * Make the contact history of the last evaluation the committed one (once per step, after the one
     * evaluation with historyDt > 0, which already updates the pair springs in place).
     */
    void commitHistory();
    void advanceMeshAngles(const std::map<std::string, double>& parameters, double dt);
    double getMeshAngle(int mesh) const;
    void setMeshAngle(int mesh, double angle);

    const std::vector<OpenMM::Vec3>& getTorques() const { return *lastTorques; }

    // ---- loads on the meshes ----
    /**
     * The force (kJ/mol/nm) and torque (kJ/mol) the particles exert on each mesh in the last evaluation,
     * world axes; the torque is about the mesh's rotation origin (the world origin for a static mesh) and
     * includes the reaction of every rolling-friction couple.  Summed in the wall pass, per thread, and
     * reduced in thread order.
     */
    const std::vector<OpenMM::Vec3>& getMeshForces() const { return meshForce; }
    const std::vector<OpenMM::Vec3>& getMeshTorques() const { return meshTorque; }
    /** Sums of the loads over the committed steps since the last reset (commitHistory adds each step's). */
    const std::vector<OpenMM::Vec3>& getMeshForceSums() const { return meshForceSum; }
    const std::vector<OpenMM::Vec3>& getMeshTorqueSums() const { return meshTorqueSum; }
    long long getMeshLoadSteps() const { return meshLoadSteps; }
    void resetMeshLoadSums();
    const std::vector<double>& getInertia() const { return inertia; }
    const std::vector<double>& getRadii() const { return radius; }
    /** The laws of every pair of materials (numMaterials^2, row-major), for the GPU kernels' tables. */
    const std::vector<ContactLaws::DemContactParameters>& getPairLaws() const { return pairLaws; }
    int getNumMaterials() const { return numMaterials; }
    /** How much further the pair list reaches for liquid bridges (the largest rupture distance; 0 when dry). */
    double getPairBridgeReach() const { return pairBridgeReach; }
    /** Per particle material: how much further the wall candidates reach for liquid bridges (0 when dry). */
    const std::vector<double>& getWallBridgeReach() const { return wallBridgeReach; }
    /** The laws of every (mesh, particle material), numMaterials per mesh. */
    const std::vector<ContactLaws::DemContactParameters>& getWallLaws() const { return wallLaws; }
    int getNumMeshes() const { return (int) meshes.size(); }
    /** What the GPU kernels copy of mesh m: its triangles, topology, elements at angle 0 and rotation. */
    struct MeshView {
        const std::vector<int>& triangles;
        const std::vector<int>& edgeNeighbor;
        const std::vector<int>& fanStart;
        const std::vector<int>& fan;
        const std::vector<TriangleGeometry::Element>& referenceElements;
        int numVertices;
        bool rotating;
        OpenMM::Vec3 origin, axis;
        double maxAxisDistance;
    };
    MeshView getMeshView(int m) const {
        const Mesh& mesh = meshes[m];
        return {mesh.triangles, mesh.edgeNeighbor, mesh.fanStart, mesh.fan, mesh.referenceElements, (int) mesh.reference.size(),
                mesh.rotating, mesh.origin, mesh.axis, mesh.maxAxisDistance};
    }
    OpenMM::Vec3 getMeshAngularVelocity(int m, const std::map<std::string, double>& parameters) const {
        return meshAngularVelocity(meshes[m], parameters);
    }
    DemContactStatistics getStatistics() const {
        DemContactStatistics s = stats;
        s.tangentialHistorySlots = (long long) (pairXi.size() + wallHistory.size());
        return s;
    }
    void writeCheckpoint(std::ostream& stream) const;
    void readCheckpoint(std::istream& stream);

private:
    static constexpr int MaxWallContacts = 8;
    static constexpr int BlocksPerThread = 16;
    static constexpr int NearEntryInts = 3;   // a near-list entry: pair-list entry, partner's row, row
    static constexpr int PairBatch = 32;      // contacts the pair loop's first pass collects ahead of the second
    static constexpr double NearSkinFraction = 0.1;   // the near list's first skin, as a fraction of the pair list's
    static constexpr double NearWallSkinFraction = 0.1;   // the near wall list's skin, as a fraction of the pair list's
    // xi: the tangential spring; bridged: a liquid bridge joins the particle to the mesh here
    struct WallHistory { int mesh, triangle, bridged; OpenMM::Vec3 normal, xi; };
    struct Mesh {
        std::vector<OpenMM::Vec3> reference;
        std::vector<int> triangles;
        std::vector<TriangleGeometry::Element> referenceElements, elements;  // at angle 0, and now
        std::vector<int> edgeNeighbor;      // 3 per triangle: the triangle across each edge, -1 on a boundary
        std::vector<int> fanStart, fan;     // triangles around each vertex (CSR)
        int material;
        double stiffness;
        bool rotating;
        OpenMM::Vec3 origin, axis;
        double maxAxisDistance;
        std::string rpmParameter;
        // angle = angleBase + steps*omegaBase*dtBase: no drift from summing small increments
        double angleBase = 0.0, omegaBase = 0.0, dtBase = 0.0;
        long long stepsSinceBase = 0;
        double elementsAngle = 0.0, angleAtBuild = 0.0;
        bool elementsValid = false;   // every element is at elementsAngle
        // A turning mesh's triangles that a wall contact search can read until the next list build: the
        // particles' candidates, the triangles across their edges and those around their vertices (set
        // with the wall candidates).  Between builds only these are turned at each step.
        std::vector<int> reachable;
        double reachableAngle = 0.0;
        bool reachableValid = false;  // every reachable element is at reachableAngle
    };
    struct WallCandidate { int mesh, triangle, feature; OpenMM::Vec3 point; double distance2; };
    /** A contact of the pair loop's batch between the stages of its evaluation (its two rows are in the
        batch): its law, geometry and kinematics (and the distance that says whether its spheres touch),
        then its law's first part and spring. */
    struct PairContactStage {
        bool touching;
        const ContactLaws::DemContactParameters* law;
        ContactLaws::DemContactInput input;
        OpenMM::Vec3 separation;   // x_i - x_j
        double distance2, distance, inverseDistance, sumRadii;
        ContactLaws::DemContactOutput output;
        ContactLaws::DemContactTrial trial;
        OpenMM::Vec3 xi;
    };
    /** What one thread owns during an evaluation or a list build; sized once, reused every step. */
    struct ThreadScratch {
        std::vector<OpenMM::Vec3> force, torque;  // pair forces of threads > 0 (row order), kept zero between uses
        std::vector<char> touched;                // which rows of force and torque are not zero
        std::vector<WallCandidate> wall;
        std::vector<int> found, entries, counts;
        std::vector<PairContactStage> pairStages;   // the pair loop's batch of contacts
        std::vector<int> wallNear;                // the wall loop's particles (slots) near enough to a wall plane
        double energy, wallEnergy;
        double dissipation[6];   // this step's: normal damping, tangential damping, sliding, rolling, capillary, bridge viscous
        bool lawFault;           // a normal law gave NaN; its inputs:
        double lawFaultVariables[ContactLaws::NormalLawProgram::NumVariables];
        std::vector<OpenMM::Vec3> meshForce, meshTorque;  // this thread's part of the loads on each mesh
        int pairContacts, face, edge, vertex, bridges;
        long long dropped;
        double maxOverlap;
        double maxDisp2, maxNearDisp2;   // largest squared displacements since the list's and the near list's builds
        long long nearEntries;           // entries this thread put in the near list at its last build
        long long nearWallRemakes = 0;   // particles whose near wall list this thread remade (for the profile)
    };
    /**
     * The particle-order arrays of one evaluation, and their row-order copies that the pair loop reads and
     * writes (gathered along the rows at the start of the evaluation, the forces and torques scattered
     * back per particle before its wall contacts): the pair loop then reads its partners' state from
     * memory in the order of the rows, however the particles are numbered.  Null spins: none; a damping
     * array equal to its history array is gathered once.
     */
    struct EvaluationState {
        const DemRowState* rows;                              // non-null: the caller's state is in row order
        const std::vector<OpenMM::Vec3>* x;                   // particle order (null with rows)
        const OpenMM::Vec3 *vHist, *vDamp, *wHist, *wDamp;   // particle order
        OpenMM::Vec3 *forces, *torques;                       // particle order
        bool clearForces, clearTorques;                       // else the pair forces add to what is there
        const OpenMM::Vec3 *rowX, *rowVHist, *rowVDamp, *rowWHist, *rowWDamp;  // row order
        OpenMM::Vec3 *rowForce, *rowTorque;                   // row order: thread 0's pair forces
    };
    /** compute and computeRows: one evaluation of the state `st` (its row views set here). */
    double evaluate(EvaluationState& st, const std::map<std::string, double>& parameters, const DemEvaluationInputs& inputs,
                    std::vector<OpenMM::Vec3>& torques);
    /** Rebuild the lists from state kept in row order: the positions in particle order for the build, then
        the caller's arrays permuted to the new rows. */
    void rebuildRows(const DemRowState& rows);
    struct Profile {
        bool enabled = false;
        std::string path;
        long long evaluations = 0, builds = 0;
        long long unmeasured = 0;   // evaluations whose displacements the travel bounds made unnecessary
        double total = 0, check = 0, build = 0, pairs = 0, walls = 0;
        double pairList = 0, wallList = 0;   // the two parts of the list builds (the first one included)
        double first = -1.0;  // the first evaluation, excluded from the totals
    };

    // meshes (DemMeshes.cpp)
    void initializeMeshes(const DemForce& force);
    // neighbour lists: the rebuild as a whole (DemEngine.cpp), the pair list (DemPairList.cpp), the wall
    // candidates (DemWallContacts.cpp)
    void buildNeighborLists(const std::vector<OpenMM::Vec3>& positions);
    void buildPairList(const std::vector<OpenMM::Vec3>& positions, double cutoff);
    void buildWallCandidates(const std::vector<OpenMM::Vec3>& positions);
    template <class Collect>
    void buildPerParticleLists(Collect collect, std::vector<int>& start, std::vector<int>& entries);
    void setPairRows();
    /**
     * Gather rows [begin, end) of rowPositions; return their largest squared displacement since the list's
     * build, and set maxNear2 to that since the near list's.
     */
    double gatherRowPositions(const std::vector<OpenMM::Vec3>& positions, int begin, int end, double& maxNear2);
    /** The same displacements for positions already in row order (gathering nothing; with measure false,
        none: 0 is returned); also clears rows [begin, end) of f and q. */
    double rowDisplacements(const DemRowState& rows, int begin, int end, bool measure, double& maxNear2) const;
    /** Gather rows [begin, end) of the state's row-order arrays (and set those of the forces and torques). */
    void gatherRowState(const EvaluationState& state, int begin, int end);
    bool displacementNeedsRebuild(double maxDisp2) const;
    // Upper bounds on the largest travel since the pair list's and the near list's builds, summed from the
    // callers' DemRowState::travelBound and set again from each measurement (negative: unknown).  When they
    // show that neither list can be due, the measurement, a pass over every particle, is skipped: the
    // verdicts, and so every trajectory, are those the measurement would give.
    double travelSinceBuild = -1.0, travelSinceNear = -1.0;
    double positionExtent = 0.0;   // the largest |x| at the pair list's build, plus its skin: sets the round-off
    void setPositionExtent();      // from positionsAtBuild
    /** A caller's travel bound with the round-off of one drift and of the measured distances added. */
    double travelWithRoundOff(double bound) const;
    /** Whether the bounds, with a step of `bound` more travel, show that neither list is due (DemPairList.cpp). */
    bool travelBoundsSayStill(double bound) const;
    /** The near list of rows [begin, end) from the pair list, at the positions of rowPositions, with skin
     * `margin`; returns the number of entries it holds (DemPairList.cpp). */
    long long buildNearRows(int begin, int end, double margin);
    template <bool Springs, bool Bridges>
    long long buildNearRowsWith(int begin, int end, double margin);
    bool nearListNeedsRebuild(double maxNear2) const;

    /** Every element of the mesh at `angle` (for a list build, which may read any of them). */
    void updateMeshElements(Mesh& mesh, double angle);
    /** Ready mesh.elements for `angle`; true when they must still be turned (rotateMeshElements), false when done. */
    bool prepareMeshElements(Mesh& mesh, double angle);
    /** prepareMeshElements for the step's evaluation, which reads only the mesh's reachable elements. */
    bool prepareReachableElements(Mesh& mesh, double angle);
    /** Turn the elements which[begin..end) (which null: begin..end themselves) to `angle`. */
    void rotateMeshElements(Mesh& mesh, double angle, const int* which, int begin, int end) const;
    /** Each turning mesh's reachable triangles, from the wall candidates. */
    void setReachableElements();
    double meshAngle(const Mesh& mesh) const;
    OpenMM::Vec3 meshAngularVelocity(const Mesh& mesh, const std::map<std::string, double>& parameters) const;
    /** The contacts of rows [begin, end), their forces and torques added to force and torque (row order). */
    void computePairs(int begin, int end, const EvaluationState& state, OpenMM::Vec3* force, OpenMM::Vec3* torque,
                      char* touched, ThreadScratch& out);
    template <bool Wet, bool Advance>
    void computePairsWith(int begin, int end, const EvaluationState& state, OpenMM::Vec3* force, OpenMM::Vec3* torque,
                          char* touched, ThreadScratch& out);
    /** The wall contacts of particles [begin, end); particle i's state is at index at[i] of the arrays
        (at null: at i), its forces and torques added to forces and torques there. */
    void computeWalls(int begin, int end, const int* at, const OpenMM::Vec3* x, const OpenMM::Vec3* vHist,
                      const OpenMM::Vec3* vDamp, const OpenMM::Vec3* wHist, const OpenMM::Vec3* wDamp,
                      OpenMM::Vec3* forces, OpenMM::Vec3* torques, ThreadScratch& out);
    /** The wall contacts of particle i within `reach` of its centre (its radius; more where bridges reach across a
        gap), among its `count` candidates (mesh, triangle) at `candidates`. */
    void findWallContacts(int i, const OpenMM::Vec3& x, double reach, const int* candidates, int count,
                          std::vector<WallCandidate>& found, long long& dropped) const;
    /** Whether the near wall list of slot `slot` still holds every candidate that may lie within reach of x. */
    bool nearWallHolds(int slot, const OpenMM::Vec3& x) const;
    /** The near wall list of particle i (wallParticles[slot]) made anew at x, for contacts within `reach`; its
        entries are at nearWallEntry[2 * wallStart[i]]. */
    void remakeNearWall(int slot, int i, const OpenMM::Vec3& x, double reach, ThreadScratch& out);
    /** Every particle's near wall list made anew at its next wall contacts (after the candidates changed). */
    void resetNearWallLists();
    /** The laws and parameters of every pair of materials and of every (mesh, particle material) (DemContactModel.cpp). */
    void initializeContactModel(const OpenMM::System& system, const DemForce& force);
    /** anyBridge, anyWallBridge and the lists' extra reach, from the laws. */
    void setBridgeReach();
    static void noteLawFault(const ContactLaws::DemContactParameters& p, const ContactLaws::DemContactInput& in, ThreadScratch& out);
    void reportLawFault() const;
    void resetScratch(ThreadScratch& s) const;
    template <class Engine, class F> static void forEachCheckpointVector(Engine& engine, F&& f);
    void setPartitions();
    int setWallSlots(std::vector<int>& slotOf) const;
    void moveWallHistoryToNewSlots();

    std::unique_ptr<DemThreads> ownedThreads;
    DemThreads* pool = nullptr;
    std::vector<ThreadScratch> perThread;

    // particles
    int numParticles = 0, numMaterials = 0;
    std::vector<double> radius, mass, inertia, inverseInertia;
    std::vector<int> material;
    // contact laws, chosen once: numMaterials^2 pairs, then numMaterials per mesh
    std::vector<ContactLaws::DemContactParameters> pairLaws, wallLaws;
    std::unique_ptr<ContactLaws::NormalLawProgram> normalLaw;  // the user's, if any
    double neighborListFactor, maxRadius = 0.0;
    // the Context's fixed choices, kept to refuse their change in updateParameters
    double stiffness = 0.0, tangentialStiffness = 0.0, tangentialDampingRatio = 0.0;
    DemForce::RollingModel rollingModel = DemForce::RollingContactCircle;
    DemForce::ContactModel contactModel = DemForce::ContactLinear;
    bool includeNormalSpring = false;
    std::string normalLawExpression;
    bool wallVelocityAtContactPoint, anyFriction = false;
    // Liquid bridges (the cohesion family), modelled only where the scene has them: whether any pair of the
    // particles' materials (or a particle's material and a mesh's) has one, and the largest rupture
    // distances, by which the neighbour lists reach further.
    bool anyBridge = false, anyWallBridge = false;
    double pairBridgeReach = 0.0, wallBridgeReachMax = 0.0;
    std::vector<double> wallBridgeReach;   // per particle material: the largest rupture distance to any mesh
    std::vector<Mesh> meshes;
    std::vector<OpenMM::Vec3> meshOmega;  // of the current evaluation
    std::vector<int> turningMeshes;       // meshes whose elements the current evaluation turns in parallel

    // neighbour lists, rebuilt when something has moved more than the skin allows
    bool listsBuilt = false;
    double skin = 0.0;
    std::vector<OpenMM::Vec3> positionsAtBuild;        // in row order
    std::vector<int> pairStart, pairIndex;             // CSR by rows: the rows of the neighbours j > i of particle i
    std::vector<int> pairRowParticle, pairRowOf;       // the particle of each row (cell order), the row of each particle
    std::vector<OpenMM::Vec3> rowPositions;            // positions in row order, gathered at each evaluation
    const OpenMM::Vec3* rowX = nullptr;                // the positions the pair loop reads: rowPositions, or DemRowState's
    long long rowVersion = 0;                          // rowOrderVersion
    std::vector<OpenMM::Vec3> rowScratch;              // rebuildRows' particle-order positions
    std::vector<OpenMM::Vec3> rowPermuted;             // rebuildRows' permuted copies of the caller's arrays
    std::vector<int> oldRowOf;
    std::vector<OpenMM::Vec3> rowVHist, rowVDamp, rowWHist, rowWDamp, rowForce, rowTorque;  // EvaluationState's
    std::vector<double> rowRadius;   // the particles' radii in row order (the near list's test reads only these)
    /** What a contact reads of a particle besides its radius, in row order: in one record, so that a
        partner's is one cache line, not three. */
    struct alignas(32) RowConstants {
        double mass, inverseInertia;
        int material;
    };
    std::vector<RowConstants> rowConstants;
    // The near list: the entries of each row within nearSkin of touching (and those holding a spring), a
    // subsequence of the row in its order, so the contacts are found and summed in the same order as from
    // the whole row.  It is rebuilt from the pair list, without the cell grid, whenever a particle may have
    // moved half of nearSkin since its build; the pair loop's first pass then reads a few entries per row
    // instead of all (most of a row is skin).  Row r's entries are nearEntry[NearEntryInts * (nearBegin[r] + k)],
    // k < nearCount[r], each (entry e, its partner's row, row r), packed row after row within each block
    // of rows that one thread builds (a block's entries start where its rows' entries start in the pair
    // list), so that the pair loop walks a block's entries as one run, whatever the rows' lengths.
    std::vector<int> nearBegin, nearCount, nearEntry;
    std::vector<OpenMM::Vec3> positionsAtNear;  // in row order
    bool nearValid = false;
    double nearSkin = 0.0;       // the skin the near list was built with (its validity check uses it)
    double nextNearSkin = 0.0;   // the skin of its next build, chosen from the costs measured (chooseNearSkin)
    long long nearBuilds = 0, nearEntries = 0, evaluationsSinceNear = 0;
    /** After a near-list build ended the last one's life: the skin of the next build (DemPairList.cpp). */
    void chooseNearSkin(long long previousEntries, long long lifetime, int contacts);
    // Tangential springs, one per list entry; empty in a frictionless scene (no history to keep).
    std::vector<OpenMM::Vec3> pairXi;
    std::vector<char> pairActive;
    // Liquid bridges, one flag per list entry (kept, like the springs, while the pair is apart); empty when dry.
    std::vector<char> pairBridge;
    std::vector<int> wallStart, wallCandidates;        // CSR of (mesh, triangle) pairs
    // The near wall list: the candidates of each particle within nearWallSkin of its reach, a subsequence of
    // them in their order, so that the wall contacts are found, and summed, in the same order as from all of
    // them.  Each particle remakes its own (in the wall loop, on the thread that owns it) once its travel
    // since then plus the largest travel of a turning mesh's points there could have used up that skin.
    // Its entries are at nearWallEntry[2 * wallStart[i]]; what it was made at is kept per particle with
    // candidates, in particle order (the wall loop's): wallParticles[slot] is the particle of a slot, and
    // wallParticlesBefore[i] (numParticles + 1 of them) the number of those before particle i.
    struct NearWall {
        OpenMM::Vec3 at;    // the particle's position when it remade its list
        int count;          // the list's length; -1: not made since the candidates were
    };
    std::vector<NearWall> nearWall;
    std::vector<int> wallParticles, wallParticlesBefore, nearWallEntry;
    // per slot and turning mesh (nearWallTurning of them): the mesh's angle then, and whether the particle
    // has a candidate on it (else the mesh's turn cannot bring one of them nearer)
    std::vector<double> nearWallAngle;
    std::vector<char> nearWallTurns;
    std::vector<int> nearWallTurning, nearWallTurnOf;  // the turning meshes; each mesh's place among them (-1)
    double nearWallSkin = 0.0;
    std::vector<int> wallCount, wallCountTrial;
    std::vector<WallHistory> wallHistory, wallHistoryTrial;  // MaxWallContacts per wall slot
    std::vector<int> wallSlot;                         // each particle's slot, -1 for one without wall candidates
    bool keepWallHistory = false;
    std::vector<int> pairSplit, wallSplit;             // blocks of particles, dealt to the threads in turn; set at each build
    std::vector<long long> wallWeight;                 // prefix of the per-particle work of the wall phase
    // list-build scratch, kept to avoid reallocating
    CellGrid grid;
    std::vector<double> sortedRadius;   // in the grid's order, for the pair-list search
    std::vector<char> sortedFixed;
    struct WallBuild {
        std::vector<int> packed, large;            // (mesh, triangle) of each id; ids tested everywhere
        std::vector<int> cellStart, cellTriangles, fill;  // CSR of the ids in each grid cell
    } wallBuild;
    std::vector<int> newStart, newIndex, newRowParticle, newRowOf, newWallSlot;
    std::vector<OpenMM::Vec3> newXi;
    std::vector<char> newActive, newBridge;

    DemEvaluationInputs contextInputs;
    // inputs of the current evaluation, from its DemEvaluationInputs
    double historyDt = 0.0, guardDt = 0.0;

    std::vector<OpenMM::Vec3> ownTorques;                      // for evaluations that bring no torque array
    const std::vector<OpenMM::Vec3>* lastTorques = &ownTorques;  // the torques of the last evaluation
    DemContactStatistics stats;
    // loads on the meshes: of the last evaluation, and summed over the committed steps since a reset
    std::vector<OpenMM::Vec3> meshForce, meshTorque, meshForceSum, meshTorqueSum;
    long long meshLoadSteps = 0;
    Profile profile;
};

/**
 * Context inputs for the lifetime of this object, then the previous ones again (also when the evaluation
 * throws): how a step hands its inputs to its evaluation through Context::calcForcesAndEnergy.
 */
class ScopedContextInputs {
public:
    ScopedContextInputs(DemEngine& engine, const DemEvaluationInputs& inputs) : engine(engine), previous(engine.getContextInputs()) {
        engine.setContextInputs(inputs);
    }
    ~ScopedContextInputs() { engine.setContextInputs(previous); }
    ScopedContextInputs(const ScopedContextInputs&) = delete;
    ScopedContextInputs& operator=(const ScopedContextInputs&) = delete;
private:
    DemEngine& engine;
    DemEvaluationInputs previous;
};

/**
 * The narrow interface through which a DemIntegrator kernel of the Reference and CPU platforms reaches
 * the engine of its System's DemForce: those platforms' DemForce kernels implement it, and the
 * integrator finds it through the System's DemForce (as OpenMM's Drude integrators find their force),
 * whatever the kernel's class.
 */
class DemEngineOwner {
public:
    virtual DemEngine& getEngine() = 0;
protected:
    ~DemEngineOwner() = default;
};

} // namespace OpenMMDem

#endif
