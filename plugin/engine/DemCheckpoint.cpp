// The engine's checkpoint: mesh angles, neighbour lists and contact history, written and read in
// one order (forEachCheckpointVector), under a format tag that a reader of another format names.
#include "DemEngine.h"
#include "openmm/OpenMMException.h"
#include <cctype>
#include <cstdint>
#include <initializer_list>
#include <istream>
#include <ostream>
#include <string>

using namespace OpenMMDem;
using namespace OpenMM;
using namespace OpenMMDem::ContactLaws;
using namespace OpenMMDem::TriangleGeometry;

namespace {

template <class T> void writeVector(std::ostream& out, const std::vector<T>& v) {
    std::uint64_t n = v.size();
    out.write((const char*) &n, sizeof(n));
    if (n > 0)
        out.write((const char*) v.data(), sizeof(T) * n);
}

template <class T> void readVector(std::istream& in, std::vector<T>& v) {
    std::uint64_t n;
    in.read((char*) &n, sizeof(n));
    if (!in || n > (std::uint64_t(1) << 34))
        throw OpenMMException("DemForce checkpoint is corrupt or truncated");
    v.resize(n);
    if (n > 0)
        in.read((char*) v.data(), sizeof(T) * n);
}

template <class T> void writeValue(std::ostream& out, const T& x) { out.write((const char*) &x, sizeof(T)); }
template <class T> void readValue(std::istream& in, T& x) { in.read((char*) &x, sizeof(T)); }

// DEM5: DEM3, the sums of the loads on the meshes and the dissipated energies.
// DEM6: DEM5 and the liquid bridges (a flag per pair-list entry and per wall contact, the bridges' work).
const std::uint32_t CheckpointMagic = 0x44454d36;  // "DEM6"
const std::uint32_t PreviousMagic = 0x44454d35;    // "DEM5", before liquid bridges

/** The four characters of a checkpoint format tag, most significant first ("DEM5"). */
std::string formatName(std::uint32_t magic) {
    std::string name;
    for (int shift = 24; shift >= 0; shift -= 8) {
        char c = (char) ((magic >> shift) & 0xff);
        name += std::isprint((unsigned char) c) ? c : '?';
    }
    return name;
}

} // namespace

template <class Engine, class F>
void DemEngine::forEachCheckpointVector(Engine& engine, F&& f) {
    // The neighbour lists and contact history, in checkpoint order: one list for writing and reading.
    f(engine.positionsAtBuild);
    f(engine.pairStart);
    f(engine.pairRowParticle);
    f(engine.pairIndex);
    f(engine.pairXi);
    f(engine.pairActive);
    f(engine.pairBridge);
    f(engine.wallStart);
    f(engine.wallCandidates);
    f(engine.wallCount);
    f(engine.wallHistory);
}

void DemEngine::writeCheckpoint(std::ostream& out) const {
    writeValue(out, CheckpointMagic);
    writeValue(out, numParticles);
    std::uint64_t numMeshes = meshes.size();
    writeValue(out, numMeshes);
    for (const Mesh& mesh : meshes) {
        writeValue(out, mesh.angleBase);
        writeValue(out, mesh.omegaBase);
        writeValue(out, mesh.dtBase);
        writeValue(out, mesh.stepsSinceBase);
        writeValue(out, mesh.angleAtBuild);
    }
    char built = listsBuilt;
    writeValue(out, built);
    writeValue(out, skin);
    forEachCheckpointVector(*this, [&](const auto& v) { writeVector(out, v); });
    writeValue(out, stats.duplicateWallContactsRemoved);
    writeValue(out, stats.neighborListBuilds);
    writeVector(out, meshForceSum);
    writeVector(out, meshTorqueSum);
    writeValue(out, meshLoadSteps);
    for (double d : {stats.dissipatedNormalDamping, stats.dissipatedTangentialDamping, stats.dissipatedSliding, stats.dissipatedRolling,
                     stats.dissipatedCapillary, stats.dissipatedBridgeViscous})
        writeValue(out, d);
}

void DemEngine::readCheckpoint(std::istream& in) {
    std::uint32_t magic;
    int n;
    std::uint64_t numMeshes;
    readValue(in, magic);
    if (in && magic == PreviousMagic)
        throw OpenMMException("DemForce checkpoint has format 'DEM5', written by an openmm-dem from before liquid bridges; "
                              "this build reads '" + formatName(CheckpointMagic) + "' (its contact history also holds the "
                              "bridges).  Finish that run with the version that wrote it, or start it again");
    if (in && magic != CheckpointMagic)
        throw OpenMMException("DemForce checkpoint has format '" + formatName(magic) + "', this build reads '" +
                              formatName(CheckpointMagic) + "': it was written by another version of openmm-dem, "
                              "or is not a DemForce checkpoint");
    readValue(in, n);
    readValue(in, numMeshes);
    if (!in || n != numParticles || numMeshes != meshes.size())
        throw OpenMMException("DemForce checkpoint does not match this System (particles or meshes differ)");
    for (Mesh& mesh : meshes) {
        readValue(in, mesh.angleBase);
        readValue(in, mesh.omegaBase);
        readValue(in, mesh.dtBase);
        readValue(in, mesh.stepsSinceBase);
        readValue(in, mesh.angleAtBuild);
        mesh.elementsValid = false;
        mesh.reachableValid = false;
    }
    char built;
    readValue(in, built);
    listsBuilt = built;
    readValue(in, skin);
    forEachCheckpointVector(*this, [&](auto& v) { readVector(in, v); });
    readValue(in, stats.duplicateWallContactsRemoved);
    readValue(in, stats.neighborListBuilds);
    readVector(in, meshForceSum);
    readVector(in, meshTorqueSum);
    readValue(in, meshLoadSteps);
    for (double* d : {&stats.dissipatedNormalDamping, &stats.dissipatedTangentialDamping, &stats.dissipatedSliding, &stats.dissipatedRolling,
                      &stats.dissipatedCapillary, &stats.dissipatedBridgeViscous})
        readValue(in, *d);
    if (!in)
        throw OpenMMException("DemForce checkpoint is truncated");
    if (meshForceSum.size() != meshes.size() || meshTorqueSum.size() != meshes.size())
        throw OpenMMException("DemForce checkpoint does not match this System (loads on the meshes)");
    if ((pairStart.size() != (size_t) numParticles + 1 || pairRowParticle.size() != (size_t) numParticles ||
         positionsAtBuild.size() != (size_t) numParticles) && !pairStart.empty())
        throw OpenMMException("DemForce checkpoint does not match this System (neighbour list)");
    if (listsBuilt) {
        setPairRows();
        setPositionExtent();
    }
    travelSinceBuild = travelSinceNear = -1.0;   // measured again at the next evaluation
    if (anyBridge ? pairBridge.size() != pairIndex.size() : !pairBridge.empty())
        throw OpenMMException("DemForce checkpoint does not match this System (liquid bridges: the scene " +
                              std::string(anyBridge ? "has them, the checkpoint's has none" : "has none, the checkpoint's has them") + ")");
    if (wallStart.size() != (size_t) numParticles + 1 && !wallStart.empty())
        throw OpenMMException("DemForce checkpoint does not match this System (wall candidates)");
    int slots = 0;
    if (listsBuilt && !wallStart.empty())
        slots = setWallSlots(wallSlot);
    else
        wallSlot.assign(numParticles, -1);
    if (keepWallHistory && listsBuilt && wallHistory.size() != (size_t) slots * MaxWallContacts)
        throw OpenMMException("DemForce checkpoint does not match this System (wall contact history)");
    wallCountTrial.assign(numParticles, 0);
    wallHistoryTrial.assign(wallHistory.size(), WallHistory());
    resetNearWallLists();
    if (listsBuilt)
        setPartitions();
}
