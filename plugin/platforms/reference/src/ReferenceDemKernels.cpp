#include "ReferenceDemKernels.h"
#include "DemParallel.h"
#include "openmmdem/internal/DemForceImpl.h"
#include "openmm/OpenMMException.h"
#include "openmm/internal/ContextImpl.h"
#include "openmm/reference/ReferencePlatform.h"
#include <atomic>
#include <cfloat>
#include <cmath>
#include <cstdint>
#include <istream>
#include <ostream>
#include <string>
#include <sstream>

using namespace OpenMMDem;
using namespace OpenMM;

namespace {
ReferencePlatform::PlatformData& platformData(ContextImpl& context) {
    return *reinterpret_cast<ReferencePlatform::PlatformData*>(context.getPlatformData());
}
const std::uint32_t IntegratorMagic = 0x44454d49;  // "DEMI"

template <class T> void writeVector(std::ostream& out, const std::vector<T>& v) {
    std::uint64_t n = v.size();
    out.write((const char*) &n, sizeof(n));
    out.write((const char*) v.data(), sizeof(T) * n);
}
template <class T> void readVector(std::istream& in, std::vector<T>& v, size_t expected) {
    std::uint64_t n = 0;
    in.read((char*) &n, sizeof(n));
    if (!in || n != expected)
        throw OpenMMException("DemIntegrator checkpoint does not match this System");
    v.resize(n);
    in.read((char*) v.data(), sizeof(T) * n);
}
}

// ---------------------------------------------------------------- force

void ReferenceCalcDemForceKernel::initialize(const System& system, const DemForce& force) {
    engine.initialize(system, force);
}

double ReferenceCalcDemForceKernel::execute(ContextImpl& context, bool includeForces, bool includeEnergy) {
    ReferencePlatform::PlatformData& data = platformData(context);
    std::vector<Vec3>* forces = data.forces;
    if (!includeForces) {
        // The engine always produces forces; keep them out of the Context's array.
        scratchForces.assign(data.forces->size(), Vec3());
        forces = &scratchForces;
    }
    return engine.compute(*data.positions, *data.velocities, *forces, context.getParameters(), engine.getContextInputs());
}

void ReferenceCalcDemForceKernel::copyParametersToContext(ContextImpl& context, const DemForce& force) {
    engine.updateParameters(context.getSystem(), force);
}

// ---------------------------------------------------------------- integrator

void ReferenceIntegrateDemStepKernel::initialize(ContextImpl& context, const DemIntegrator& integrator) {
    const System& system = context.getSystem();
    int n = system.getNumParticles();
    masses.resize(n);
    inverseMass.resize(n);
    inverseInertia.assign(n, 0.0);
    fixedParticles.clear();
    for (int i = 0; i < n; i++) {
        masses[i] = system.getParticleMass(i);
        if (!(masses[i] >= 0.0) || !std::isfinite(masses[i]))
            throw OpenMMException("DemIntegrator: particle " + std::to_string(i) + " has mass " + std::to_string(masses[i]) +
                                  "; a granule needs a positive mass (or 0: a fixed particle)");
        // OpenMM's convention: a particle of mass 0 is fixed (no kick, no gravity, no spin)
        inverseMass[i] = masses[i] > 0.0 ? 1.0 / masses[i] : 0.0;
        if (masses[i] == 0.0)
            fixedParticles.push_back(i);
    }
    gravityScale.assign(n, 1.0);
    for (int i : fixedParticles)
        gravityScale[i] = 0.0;
    spins.assign(n, Vec3());
    cachedForces.assign(n, Vec3());
    cachedTorques.assign(n, Vec3());
    predictedVelocities.assign(n, Vec3());
    predictedSpins.assign(n, Vec3());
    cachedSpins.assign(n, Vec3());
    forcesValid = false;
    engine = nullptr;
    onlyForceGroup = -1;
    // The System's DemForce, as OpenMM's Drude integrators find theirs; then its kernel's engine, through
    // the narrow interface this platform's DemForce kernels implement (DemEngineOwner).
    const DemForce* demForce = nullptr;
    int found = 0;
    for (int i = 0; i < system.getNumForces(); i++)
        if (const DemForce* f = dynamic_cast<const DemForce*>(&system.getForce(i))) {
            demForce = f;
            found++;
        }
    if (found > 1)
        throw OpenMMException("DemIntegrator supports one DemForce per System, found " + std::to_string(found));
    if (demForce != nullptr) {
        DemEngineOwner* owner = nullptr;
        for (ForceImpl* impl : context.getForceImpls())
            if (&impl->getOwner() == demForce)
                owner = dynamic_cast<DemEngineOwner*>(&static_cast<DemForceImpl*>(impl)->getKernel().getImpl());
        if (owner == nullptr)
            throw OpenMMException("DemIntegrator: the DemForce kernel of this platform does not share the integrator's engine");
        engine = &owner->getEngine();
        if (system.getNumForces() == 1)
            onlyForceGroup = demForce->getForceGroup();
    }
    if (engine != nullptr) {
        const std::vector<double>& inertia = engine->getInertia();
        for (int i = 0; i < n; i++)
            inverseInertia[i] = inertia[i] > 0.0 ? 1.0 / inertia[i] : 0.0;   // a fixed particle does not turn
        // A sphere that moves more than half its radius in one step can cross a wall's plane or a
        // neighbour before the contact is resolved (tunnelling): that is reported, never silent.
        const std::vector<double>& radii = engine->getRadii();
        maxStepTravel2.resize(n);
        for (int i = 0; i < n; i++)
            maxStepTravel2[i] = 0.25 * radii[i] * radii[i];
        engine->setContextInputs(contextInputs(integrator.getStepSize()));
    }
}

DemEvaluationInputs ReferenceIntegrateDemStepKernel::contextInputs(double dt) const {
    // An evaluation outside a step: the current spins, the springs as committed.
    DemEvaluationInputs in;
    in.spins = &spins;
    in.guardDt = dt;
    return in;
}

bool ReferenceIntegrateDemStepKernel::evaluatesDirectly(const DemIntegrator& integrator) const {
    return engine != nullptr && onlyForceGroup >= 0 && (integrator.getIntegrationForceGroups() & (1 << onlyForceGroup)) != 0;
}

void ReferenceIntegrateDemStepKernel::evaluateForces(ContextImpl& context, const DemIntegrator& integrator,
                                                     const DemEvaluationInputs& inputs) {
    if (evaluatesDirectly(integrator)) {
        // The DemForce is the System's only force: evaluate it here, into the integrator's own arrays,
        // without the platform's per-evaluation work for forces that are not there (on the CPU platform
        // a float copy of the positions and the clearing and summing of per-thread force buffers).
        // The forces are the same to the bit: those buffers would only add zeros.
        // The engine sets every particle's force and torque (it sums the pair forces in its own arrays and
        // writes them out per particle), so nothing needs clearing first.
        ReferencePlatform::PlatformData& data = platformData(context);
        engine->compute(*data.positions, *data.velocities, cachedForces, context.getParameters(), inputs, true,
                        &cachedTorques, true);
    }
    else {
        // Through the Context (other forces too): its evaluation of the DemForce takes these inputs.
        if (engine != nullptr) {
            ScopedContextInputs scope(*engine, inputs);
            context.calcForcesAndEnergy(true, false, integrator.getIntegrationForceGroups());
        }
        else
            context.calcForcesAndEnergy(true, false, integrator.getIntegrationForceGroups());
        cachedForces = *platformData(context).forces;
        if (engine != nullptr)
            cachedTorques = engine->getTorques();
    }
}

void ReferenceIntegrateDemStepKernel::execute(ContextImpl& context, const DemIntegrator& integrator, int steps) {
    if (steps <= 0)
        return;
    ReferencePlatform::PlatformData& data = platformData(context);
    std::vector<Vec3>& x = *data.positions;
    std::vector<Vec3>& v = *data.velocities;
    const double dt = integrator.getStepSize();
    const Vec3 g = integrator.getGravity();
    const int n = (int) x.size();
    const bool predicted = integrator.getDampingScheme() == DemIntegrator::DampingPredicted;
    // The inputs of the evaluations outside a step follow the step size; each step's own evaluation gets
    // its inputs in one piece (below).
    const DemEvaluationInputs outside = contextInputs(dt);
    if (engine != nullptr)
        engine->setContextInputs(outside);
    DemEvaluationInputs inStep = outside;
    inStep.historyDt = dt;
    if (predicted) {
        inStep.dampingVelocities = &predictedVelocities;
        inStep.dampingSpins = &predictedSpins;
    }
    // A NaN spreads to every particle it touches within a step: name the first one before it does.  A
    // state set from outside is checked here; the state each step leaves is checked at its end (below).
    // The per-particle loops run on the engine's threads: none (serial) on Reference, the CPU platform's
    // Threads on CPU.
    DemThreads* threads = engine != nullptr ? engine->getThreads() : nullptr;
    const int T = numThreadsOf(threads);
    std::atomic<int> firstBad(n), firstFast(n);
    auto lowerTo = [](std::atomic<int>& first, int i) {   // first = min(first, i), from any thread
        int current = first.load();
        while (i < current && !first.compare_exchange_weak(current, i)) {
        }
    };
    // Through plain pointers in the loops below: through the vectors, the compiler would reload each one's
    // data after every store.
    Vec3* __restrict xp = x.data();
    Vec3* __restrict vp = v.data();
    Vec3* __restrict wp = spins.data();
    auto finiteAt = [=](int i) { return std::isfinite(xp[i].dot(xp[i]) + vp[i].dot(vp[i]) + wp[i].dot(wp[i])); };
    auto findNonFinite = [&](int begin, int end) {
        for (int i = begin; i < end; i++)
            if (!finiteAt(i)) {
                lowerTo(firstBad, i);
                break;
            }
    };
    auto reportNonFinite = [&]() {
        int i = firstBad.load();
        if (i < n)
            throw OpenMMException("DemIntegrator: particle " + std::to_string(i) + " has a non-finite " +
                                  (!std::isfinite(x[i].dot(x[i])) ? "position" : !std::isfinite(v[i].dot(v[i])) ? "velocity" : "angular velocity") +
                                  " at step " + std::to_string(data.stepCount) +
                                  " (the simulation became unstable: reduce the time step, or check the input)");
    };
    auto reportTooFast = [&]() {
        int i = firstFast.load();
        if (i >= n)
            return;
        double speed = std::sqrt(v[i].dot(v[i]));
        double radius = 2.0 * std::sqrt(maxStepTravel2[i]);
        std::ostringstream message;
        message.precision(3);
        message << "DemIntegrator: particle " << i << " moves " << speed * dt / radius << " of its radius per step at step "
                << data.stepCount << " (speed " << speed * 1e3 << " m/s): its contacts would be missed or crossed "
                << "(tunnelling); use a time step below " << 0.1 * radius / speed * 1e-12 << " s, or find what launched it";
        throw OpenMMException(message.str());
    };
    if (!forcesValid || maybeChanged) {
        runOnThreads(threads, [&](int t) {
            int begin, end;
            blockOf(n, t, T, begin, end);
            findNonFinite(begin, end);
        });
        reportNonFinite();
    }
    if (forcesValid && maybeChanged)
        forcesValid = (x == cachedPositions && v == cachedVelocities && context.getParameters() == cachedParameters);
    maybeChanged = false;
    if (!forcesValid)
        evaluateForces(context, integrator, outside);

    // Velocity Verlet: a half kick and a drift, the one force evaluation, the second half kick.  Within
    // one call the second half kick of a step and the first of the next are one pass over the particles
    // (the loops are bound by memory, not arithmetic): the same operations in the same order as one step
    // per call, so the trajectory does not depend on how the steps are grouped into calls.
    for (int i : fixedParticles) {
        vp[i] = Vec3();
        wp[i] = Vec3();
    }
    cachedPositions.resize(n);
    cachedVelocities.resize(n);
    const bool checkTravel = !maxStepTravel2.empty();
    // After a failed check has put the state back (below), forces evaluated here are those of an in-step
    // evaluation, not what an evaluation outside a step would give: the next call evaluates again.
    const bool direct = evaluatesDirectly(integrator);
    // When the integrator evaluates the DemForce itself over several steps, the steps run in the engine's
    // row order (cell order): every array of the kick and of the evaluation is then read in the order the
    // pair loop reads it, and nothing is gathered or scattered per step.  Each particle's arithmetic is
    // the same in either order, so the trajectory is the same to the bit.
    const bool inRows = direct && steps > 1 && engine->hasRows();
    // The arrays one pass works on: particle order, or their row-order copies.
    struct Arrays {
        Vec3 *x, *v, *w, *vPredicted, *wPredicted, *force, *torque, *xKept, *vKept, *wKept;
        const double *inverseMass, *inverseInertia, *gravityScale, *travel2;
        const int* particle;   // the particle of each index (null: itself)
    };
    auto particleArrays = [&]() {
        return Arrays{xp, vp, wp, predictedVelocities.data(), predictedSpins.data(), cachedForces.data(), cachedTorques.data(),
                      cachedPositions.data(), cachedVelocities.data(), cachedSpins.data(), inverseMass.data(),
                      inverseInertia.data(), fixedParticles.empty() ? nullptr : gravityScale.data(),
                      checkTravel ? maxStepTravel2.data() : nullptr, nullptr};
    };
    auto rowArrays = [&]() {
        return Arrays{rows.x.data(), rows.v.data(), rows.w.data(), rows.vPredicted.data(), rows.wPredicted.data(),
                      rows.force.data(), rows.torque.data(), rows.xKept.data(), rows.vKept.data(), rows.wKept.data(),
                      rows.inverseMass.data(), rows.inverseInertia.data(), fixedParticles.empty() ? nullptr : rows.gravityScale.data(),
                      checkTravel ? rows.maxStepTravel2.data() : nullptr, engine->rowParticles().data()};
    };
    DemRowState rowState;   // its travelBound: unknown for the call's first evaluation
    driftSpeed2.resize(T);
    // Row order back to particle order: the state (and, with `forces`, the forces and torques).
    auto leaveRows = [&](bool forces) {
        const int* particle = engine->rowParticles().data();
        runOnThreads(threads, [&](int t) {
            int begin, end;
            blockOf(n, t, T, begin, end);
            for (int r = begin; r < end; r++) {
                const int i = particle[r];
                xp[i] = rows.x[r];
                vp[i] = rows.v[r];
                wp[i] = rows.w[r];
                if (forces) {
                    cachedForces[i] = rows.force[r];
                    cachedTorques[i] = rows.torque[r];
                }
            }
        });
    };
    if (inRows) {
        for (std::vector<Vec3>* a : {&rows.x, &rows.v, &rows.w, &rows.vPredicted, &rows.wPredicted, &rows.force, &rows.torque,
                                     &rows.xKept, &rows.vKept, &rows.wKept})
            a->resize(n);
        if (rows.version != engine->rowOrderVersion())
            gatherRowConstants();
        const int* particle = engine->rowParticles().data();
        runOnThreads(threads, [&](int t) {
            int begin, end;
            blockOf(n, t, T, begin, end);
            for (int r = begin; r < end; r++) {
                const int i = particle[r];
                rows.x[r] = xp[i];
                rows.v[r] = vp[i];
                rows.w[r] = wp[i];
                rows.force[r] = cachedForces[i];
                rows.torque[r] = cachedTorques[i];
            }
        });
        rowState.x = rows.x.data();
        rowState.v = rows.v.data();
        rowState.w = rows.w.data();
        rowState.vDamp = predicted ? rows.vPredicted.data() : nullptr;
        rowState.wDamp = predicted ? rows.wPredicted.data() : nullptr;
        rowState.f = rows.force.data();
        rowState.q = rows.torque.data();
    }
    // The acceleration's half kick (a dt/2), which serves the second half kick of a step and the first of
    // the next alike.
    auto halfKickOf = [=](const Arrays& k, int i) {
        return (k.force[i] * k.inverseMass[i] + (k.gravityScale != nullptr ? g * k.gravityScale[i] : g)) * (0.5 * dt);
    };
    // The first half kick and the drift of particle i's v, w and x, and the velocities fed to the dashpots.
    auto firstHalfKickAndDrift = [=](const Arrays& k, int i, const Vec3& halfKick, Vec3& v, Vec3& w, Vec3& x) {
        const Vec3 alphaHalf = k.torque[i] * k.inverseInertia[i] * (0.5 * dt);
        v += halfKick;
        w += alphaHalf;
        x += v * dt;
        if (predicted) {
            k.vPredicted[i] = v + halfKick;
            k.wPredicted[i] = w + alphaHalf;
        }
    };
    {
        const Arrays k = inRows ? rowArrays() : particleArrays();
        runOnThreads(threads, [&](int t) {
            int begin, end;
            blockOf(n, t, T, begin, end);
            for (int i = begin; i < end; i++)
                firstHalfKickAndDrift(k, i, halfKickOf(k, i), k.v[i], k.w[i], k.x[i]);
        });
    }
    for (int step = 0; step < steps; step++) {
        const bool another = step + 1 < steps;
        if (engine != nullptr)
            engine->advanceMeshAngles(context.getParameters(), dt);
        try {
            if (inRows)
                engine->computeRows(rowState, context.getParameters(), inStep, &cachedTorques);
            else
                evaluateForces(context, integrator, inStep);
        }
        catch (...) {
            forcesValid = false;
            if (inRows)
                leaveRows(false);   // the state as the particle-order steps would leave it
            throw;
        }
        if (inRows && rows.version != engine->rowOrderVersion())
            gatherRowConstants();   // the lists were rebuilt: the rows are other particles now
        if (engine != nullptr)
            engine->commitHistory();
        // Second half kick; keep the state the cached forces belong to (and, when another step follows in
        // this pass, its spins, so that a failed check can put the step's end state back exactly).
        const Arrays k = inRows ? rowArrays() : particleArrays();
        runOnThreads(threads, [&](int t) {
            int begin, end;
            blockOf(n, t, T, begin, end);
            int bad = n, fast = n;
            double maxV2 = 0.0;   // of the next step's drift, for its travel bound
            Vec3* __restrict x = k.x;
            Vec3* __restrict vel = k.v;
            Vec3* __restrict w = k.w;
            const Vec3* __restrict torque = k.torque;
            const double* __restrict invInertia = k.inverseInertia;
            const double* __restrict travel2 = k.travel2;
            Vec3* __restrict xKept = k.xKept;
            Vec3* __restrict vKept = k.vKept;
            Vec3* __restrict wKept = k.wKept;
            for (int i = begin; i < end; i++) {
                const Vec3 halfKick = halfKickOf(k, i);   // for both half kicks
                Vec3 xi = x[i];
                Vec3 vi = vel[i] + halfKick;
                Vec3 wi = w[i] + torque[i] * (invInertia[i] * 0.5 * dt);
                xKept[i] = xi;
                vKept[i] = vi;
                const double v2 = vi.dot(vi);
                // the first bad particle by number, whatever the order of the pass
                if (!std::isfinite(xi.dot(xi) + v2 + wi.dot(wi)))
                    bad = std::min(bad, k.particle != nullptr ? k.particle[i] : i);
                if (travel2 != nullptr && v2 * dt * dt > travel2[i])
                    fast = std::min(fast, k.particle != nullptr ? k.particle[i] : i);
                if (another) {
                    wKept[i] = wi;
                    firstHalfKickAndDrift(k, i, halfKick, vi, wi, xi);
                    x[i] = xi;
                    maxV2 = std::max(maxV2, vi.dot(vi));
                }
                vel[i] = vi;
                w[i] = wi;
            }
            driftSpeed2[t] = maxV2;
            if (bad < n)
                lowerTo(firstBad, bad);
            if (fast < n)
                lowerTo(firstFast, fast);
        });
        forcesValid = !(another && direct);
        if (inRows && another) {
            // How far any particle moved in the drift just taken: |v| dt at most (the engine adds the
            // round-off of the positions).
            double maxV2 = 0.0;
            for (int t = 0; t < T; t++)
                maxV2 = std::max(maxV2, driftSpeed2[t]);
            rowState.travelBound = std::sqrt(maxV2) * dt * (1.0 + 8.0 * DBL_EPSILON);
        }
        if (context.getParameters() != cachedParameters)   // compare, so a step allocates nothing
            cachedParameters = context.getParameters();
        data.time += dt;
        data.stepCount++;
        if (firstBad.load() < n || firstFast.load() < n) {
            if (another) {
                // The next step's half kick has been taken: back to the end of this one.
                if (inRows) {
                    rows.x = rows.xKept;
                    rows.v = rows.vKept;
                    rows.w = rows.wKept;
                }
                else {
                    x = cachedPositions;
                    v = cachedVelocities;
                    spins = cachedSpins;
                }
            }
            if (inRows) {
                leaveRows(true);
                cachedPositions = x;
                cachedVelocities = v;
            }
            if (firstBad.load() < n) {
                forcesValid = false;
                reportNonFinite();
            }
            reportTooFast();
        }
    }
    if (inRows) {
        leaveRows(true);
        cachedPositions = x;   // what the kept copies hold at the end of the last step
        cachedVelocities = v;
    }
}

void ReferenceIntegrateDemStepKernel::gatherRowConstants() {
    const std::vector<int>& particle = engine->rowParticles();
    const int n = (int) particle.size();
    rows.inverseMass.resize(n);
    rows.inverseInertia.resize(n);
    rows.gravityScale.resize(n);
    rows.maxStepTravel2.resize(maxStepTravel2.empty() ? 0 : n);
    for (int r = 0; r < n; r++) {
        const int i = particle[r];
        rows.inverseMass[r] = inverseMass[i];
        rows.inverseInertia[r] = inverseInertia[i];
        rows.gravityScale[r] = gravityScale[i];
        if (!maxStepTravel2.empty())
            rows.maxStepTravel2[r] = maxStepTravel2[i];
    }
    rows.version = engine->rowOrderVersion();
}

double ReferenceIntegrateDemStepKernel::computeKineticEnergy(ContextImpl& context, const DemIntegrator& integrator) {
    const std::vector<Vec3>& v = *platformData(context).velocities;
    double energy = 0.0;
    for (size_t i = 0; i < v.size(); i++)
        energy += 0.5 * masses[i] * v[i].dot(v[i]);
    return energy;
}

double ReferenceIntegrateDemStepKernel::computeRotationalKineticEnergy(ContextImpl& context) {
    double energy = 0.0;
    for (size_t i = 0; i < spins.size(); i++)
        if (inverseInertia[i] > 0.0)
            energy += 0.5 * spins[i].dot(spins[i]) / inverseInertia[i];
    return energy;
}

void ReferenceIntegrateDemStepKernel::setAngularVelocities(const std::vector<Vec3>& omega) {
    spins = omega;
    forcesValid = false;
}

double ReferenceIntegrateDemStepKernel::getMeshAngle(int mesh) const {
    if (engine == nullptr)
        throw OpenMMException("DemIntegrator: the System has no DemForce, so no meshes");
    return engine->getMeshAngle(mesh);
}

void ReferenceIntegrateDemStepKernel::setMeshAngle(int mesh, double angle) {
    if (engine == nullptr)
        throw OpenMMException("DemIntegrator: the System has no DemForce, so no meshes");
    engine->setMeshAngle(mesh, angle);
    forcesValid = false;
}

void ReferenceIntegrateDemStepKernel::createCheckpoint(ContextImpl& context, std::ostream& out) const {
    out.write((const char*) &IntegratorMagic, sizeof(IntegratorMagic));
    char valid = forcesValid;
    out.write(&valid, 1);
    writeVector(out, spins);
    writeVector(out, cachedForces);
    writeVector(out, cachedTorques);
    std::vector<Vec3> none;
    writeVector(out, forcesValid ? cachedPositions : none);
    writeVector(out, forcesValid ? cachedVelocities : none);
    std::uint64_t numParameters = cachedParameters.size();
    out.write((const char*) &numParameters, sizeof(numParameters));
    for (const auto& p : cachedParameters) {
        std::uint64_t length = p.first.size();
        out.write((const char*) &length, sizeof(length));
        out.write(p.first.data(), length);
        out.write((const char*) &p.second, sizeof(double));
    }
    char hasEngine = engine != nullptr;
    out.write(&hasEngine, 1);
    if (engine != nullptr)
        engine->writeCheckpoint(out);
}

void ReferenceIntegrateDemStepKernel::loadCheckpoint(ContextImpl& context, std::istream& in) {
    std::uint32_t magic = 0;
    in.read((char*) &magic, sizeof(magic));
    if (!in || magic != IntegratorMagic)
        throw OpenMMException("This checkpoint was not written by a DemIntegrator Context");
    char valid = 0, hasEngine = 0;
    in.read(&valid, 1);
    size_t n = spins.size();
    readVector(in, spins, n);
    readVector(in, cachedForces, n);
    readVector(in, cachedTorques, n);
    readVector(in, cachedPositions, valid ? n : 0);
    readVector(in, cachedVelocities, valid ? n : 0);
    std::uint64_t numParameters = 0;
    in.read((char*) &numParameters, sizeof(numParameters));
    cachedParameters.clear();
    for (std::uint64_t k = 0; k < numParameters && in; k++) {
        std::uint64_t length = 0;
        in.read((char*) &length, sizeof(length));
        std::string name(length, ' ');
        in.read(&name[0], length);
        double value;
        in.read((char*) &value, sizeof(value));
        cachedParameters[name] = value;
    }
    in.read(&hasEngine, 1);
    if ((hasEngine != 0) != (engine != nullptr))
        throw OpenMMException("DemIntegrator checkpoint does not match this System (DemForce present in one only)");
    if (engine != nullptr)
        engine->readCheckpoint(in);
    forcesValid = valid;
}
