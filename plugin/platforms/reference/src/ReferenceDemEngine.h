#ifndef OPENMMDEM_REFERENCEDEMENGINE_H_
#define OPENMMDEM_REFERENCEDEMENGINE_H_

#include "openmmdem/DemForce.h"
#include "openmmdem/internal/ContactLaws.h"
#include "openmmdem/internal/TriangleGeometry.h"
#include "openmm/System.h"
#include <iosfwd>
#include <map>
#include <string>
#include <vector>

namespace OpenMMDem {

/**
 * The double-precision contact engine behind the Reference kernels: neighbour lists, contact
 * history, triangle walls and mesh motion.  The force kernel evaluates it; the integrator kernel
 * feeds it the spins and dashpot velocities, advances the meshes and commits the history.
 */
class ReferenceDemEngine {
public:
    void initialize(const OpenMM::System& system, const DemForce& force);
    /** Add contact forces to `forces`, torques to getTorques(); return the energy. */
    double compute(const std::vector<OpenMM::Vec3>& positions, const std::vector<OpenMM::Vec3>& velocities,
                   std::vector<OpenMM::Vec3>& forces, const std::map<std::string, double>& parameters);

    // ---- what the integrator sets around its one force evaluation per step ----
    void setSpins(const std::vector<OpenMM::Vec3>* spins) { this->spins = spins; }
    void setDampingInputs(const std::vector<OpenMM::Vec3>* v, const std::vector<OpenMM::Vec3>* w) { dampingVelocities = v; dampingSpins = w; }
    void setHistoryDt(double dt) { historyDt = dt; }
    void setGuardDt(double dt) { guardDt = dt; }
    /** Make the contact history of the last evaluation the committed one (once per step). */
    void commitHistory();
    void advanceMeshAngles(const std::map<std::string, double>& parameters, double dt);
    double getMeshAngle(int mesh) const;
    void setMeshAngle(int mesh, double angle);

    const std::vector<OpenMM::Vec3>& getTorques() const { return torques; }
    const std::vector<double>& getInertia() const { return inertia; }
    DemContactStatistics getStatistics() const { return stats; }
    void writeCheckpoint(std::ostream& stream) const;
    void readCheckpoint(std::istream& stream);

private:
    static constexpr int MaxWallContacts = 8;
    struct PairMaterial { double zeta, friction, rollingFriction; };
    struct WallHistory { int mesh, triangle; OpenMM::Vec3 normal, xi; };
    struct Mesh {
        std::vector<OpenMM::Vec3> reference, current;
        std::vector<int> triangles;
        std::vector<TriangleGeometry::Element> elements;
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
        bool elementsValid = false;
    };
    struct WallCandidate { int mesh, triangle, feature; OpenMM::Vec3 point; double distance2; };

    void buildNeighborLists(const std::vector<OpenMM::Vec3>& positions);
    bool needsRebuild(const std::vector<OpenMM::Vec3>& positions) const;
    void updateMeshElements(Mesh& mesh, double angle);
    double meshAngle(const Mesh& mesh) const;
    OpenMM::Vec3 meshAngularVelocity(const Mesh& mesh, const std::map<std::string, double>& parameters) const;
    double computePairs(const std::vector<OpenMM::Vec3>& x, const std::vector<OpenMM::Vec3>& vHist,
                        const std::vector<OpenMM::Vec3>& vDamp, const std::vector<OpenMM::Vec3>* wHist,
                        const std::vector<OpenMM::Vec3>* wDamp, std::vector<OpenMM::Vec3>& forces);
    double computeWalls(const std::vector<OpenMM::Vec3>& x, const std::vector<OpenMM::Vec3>& vHist,
                        const std::vector<OpenMM::Vec3>& vDamp, const std::vector<OpenMM::Vec3>* wHist,
                        const std::vector<OpenMM::Vec3>* wDamp, std::vector<OpenMM::Vec3>& forces,
                        const std::map<std::string, double>& parameters);
    void findWallContacts(int i, const OpenMM::Vec3& x, std::vector<WallCandidate>& found);
    const PairMaterial& pairMaterial(int a, int b) const { return pairMaterials[a * numMaterials + b]; }

    // particles
    int numParticles = 0, numMaterials = 0;
    std::vector<double> radius, mass, inertia;
    std::vector<int> material;
    std::vector<PairMaterial> pairMaterials;
    double stiffness, tangentialStiffness, tangentialDampingRatio, neighborListFactor, maxRadius = 0.0;
    DemForce::RollingModel rollingModel;
    bool includeNormalSpring, wallVelocityAtContactPoint, anyFriction = false;
    std::vector<Mesh> meshes;

    // neighbour lists, rebuilt when something has moved more than the skin allows
    bool listsBuilt = false;
    double skin = 0.0;
    std::vector<OpenMM::Vec3> positionsAtBuild;
    std::vector<int> pairStart, pairIndex;             // CSR, j > i
    std::vector<OpenMM::Vec3> pairXi, pairXiTrial;     // tangential springs, one per list entry
    std::vector<char> pairActive, pairActiveTrial;
    std::vector<int> wallStart, wallCandidates;        // CSR of (mesh, triangle) pairs
    std::vector<int> wallCount, wallCountTrial;
    std::vector<WallHistory> wallHistory, wallHistoryTrial;  // MaxWallContacts per particle

    // inputs of the current evaluation
    const std::vector<OpenMM::Vec3>* spins = nullptr;
    const std::vector<OpenMM::Vec3>* dampingVelocities = nullptr;
    const std::vector<OpenMM::Vec3>* dampingSpins = nullptr;
    double historyDt = 0.0, guardDt = 0.0;

    std::vector<OpenMM::Vec3> torques;
    std::vector<WallCandidate> scratch;
    DemContactStatistics stats;
};

} // namespace OpenMMDem

#endif
