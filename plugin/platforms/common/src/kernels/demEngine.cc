/*
 * The DemForce and DemIntegrator kernels in OpenMM's common compute language (one source for OpenCL and
 * CUDA).  ContactLawSource.h is pasted before this file, with DEM_REAL = mixed, so every contact law is
 * the CPU engine's own text, evaluated in double precision (mixed and double Precision alike).
 *
 * Defines set by the host: NUM_PARTICLES, MAX_NEIGHBORS (capacity of a row of the pair list),
 * NUM_BUCKETS (a power of two: cells of the hashed grid), NUM_MATERIALS, LAW_FIELDS, SCAN_THREADS,
 * DEM_MIXED (positions are posq + posqCorrection).
 *
 * status[0]: the pair list must be rebuilt; [1]: N - (first particle with a non-finite state);
 * [2]: N - (first particle that moves too far in a step); [3]: bits of an overflow (1: a fixed-point
 * force or torque of this engine, 2: a row of the pair list, 4: the Context's force buffer);
 * [4]: the state differs from the one the cached forces belong to.  Zero means "nothing"; the host
 * resets the array only when it read something other than zeros.
 *
 * The step's own words (the device decides the list rebuilds and stops after a failed check, so that the
 * host reads the status only every few steps, see "steps on the device" below): [5] list builds made;
 * [6] 1 while the step in progress rebuilds the list; [7] 1 + the step-table entry at whose start a
 * failed check (words 1-3) was seen: every later kernel of the steps returns at once; [8] 1 + the
 * step-table entry of the last build.
 */

#ifdef __OPENCL_VERSION__
#define DEM_ATOMIC_INC(p) atomic_inc(p)
#define DEM_ATOMIC_MAX(p, v) atomic_max(p, v)
#define DEM_ATOMIC_OR(p, v) atomic_or(p, v)
#else
#define DEM_ATOMIC_INC(p) atomicAdd(p, 1)
#define DEM_ATOMIC_MAX(p, v) atomicMax(p, v)
#define DEM_ATOMIC_OR(p, v) atomicOr(p, v)
#endif

DEVICE mixed3 demLoadPosition(GLOBAL const real4* RESTRICT posq, GLOBAL const real4* RESTRICT posqCorrection, int i) {
    const real4 p = posq[i];
#ifdef DEM_MIXED
    const real4 c = posqCorrection[i];
    return make_mixed3((mixed) p.x + (mixed) c.x, (mixed) p.y + (mixed) c.y, (mixed) p.z + (mixed) c.z);
#else
    return make_mixed3(p.x, p.y, p.z);
#endif
}

DEVICE void demStorePosition(GLOBAL real4* RESTRICT posq, GLOBAL real4* RESTRICT posqCorrection, int i, mixed3 x) {
#ifdef DEM_MIXED
    const real4 old = posq[i];
    const real4 p = make_real4((real) x.x, (real) x.y, (real) x.z, old.w);
    posq[i] = p;
    posqCorrection[i] = make_real4((real) (x.x - (mixed) p.x), (real) (x.y - (mixed) p.y), (real) (x.z - (mixed) p.z), 0);
#else
    posq[i] = make_real4(x.x, x.y, x.z, posq[i].w);
#endif
}

/** v * scale as 64-bit fixed point; out of range (or NaN): clamped, and bit `bit` of status[3] set. */
DEVICE mm_long demToFixed(mixed v, mixed scale, GLOBAL int* RESTRICT status, int bit) {
    mixed s = v * scale;
    if (!(fabs(s) < (mixed) 9.0e18)) {
        DEM_ATOMIC_OR(&status[3], bit);
        s = s > 0 ? (mixed) 9.0e18 : s < 0 ? (mixed) -9.0e18 : (mixed) 0;
    }
    return (mm_long) s;
}

DEVICE mixed3 demFixed3(GLOBAL const mm_long* RESTRICT a, int i, mixed inverseScale) {
    return make_mixed3((mixed) a[3 * i] * inverseScale, (mixed) a[3 * i + 1] * inverseScale, (mixed) a[3 * i + 2] * inverseScale);
}

DEVICE void demAddFixed3(GLOBAL mm_long* RESTRICT a, int i, mixed3 v, mixed scale, GLOBAL int* RESTRICT status) {
    GLOBAL mm_ulong* RESTRICT u = (GLOBAL mm_ulong*) a;   /* two's complement: the sum of the signed values */
    ATOMIC_ADD(&u[3 * i], (mm_ulong) demToFixed(v.x, scale, status, 1));
    ATOMIC_ADD(&u[3 * i + 1], (mm_ulong) demToFixed(v.y, scale, status, 1));
    ATOMIC_ADD(&u[3 * i + 2], (mm_ulong) demToFixed(v.z, scale, status, 1));
}

DEVICE int demFinite3(mixed3 v) {
    const mixed s = v.x * v.x + v.y * v.y + v.z * v.z;
    return s == s && s - s == 0;
}

/* ------------------------------------------------------------------ steps on the device */

#define DEM_S_BUILDING 6
#define DEM_S_HALTED 7
#define DEM_S_LAST_BUILD 8

/*
 * The step table (meshSteps), written by the host once for several steps: entry e, mesh m holds
 * meshSteps[2 (e NUM_MESHES + m)] = (cos a, -sin a, turn?, a), a the mesh angle of that step's evaluation,
 * and meshSteps[2 (e NUM_MESHES + m) + 1] = (the angle the previous drift's threshold was made for, the
 * angle the coming drift's threshold is made for, 0, 0).
 */

/** CommonDemEngine::rebuildThreshold2 on the device, for the angles `which` (3: a, 4: previous, 5: coming). */
DEVICE mixed demThreshold2(GLOBAL const mixed4* RESTRICT meshSteps, int entry, int which, GLOBAL const mixed* RESTRICT buildAngle,
                           GLOBAL const mixed4* RESTRICT meshFrame, mixed skin) {
    mixed threshold = 0.5 * skin;
#if NUM_MESHES > 0
    for (int m = 0; m < NUM_MESHES; m++) {
        if (meshFrame[2 * m + 1].w == 0)   /* a static mesh */
            continue;
        const mixed4 a = meshSteps[2 * (entry * NUM_MESHES + m)], b = meshSteps[2 * (entry * NUM_MESHES + m) + 1];
        const mixed angle = which == 3 ? a.w : which == 4 ? b.x : b.y;
        const mixed dTheta = fabs(angle - buildAngle[m]);
        const mixed nodeTravel = (dTheta >= (mixed) 3.14159265358979323846 ? (mixed) 2 : 2 * sin((mixed) 0.5 * dTheta)) * meshFrame[2 * m].w;
        threshold = fmin(threshold, skin - nodeTravel);
    }
#endif
    return threshold > 0 ? threshold * threshold * (1 - (mixed) 1e-12) : (mixed) -1;
}

/** A failed check of an earlier step (non-finite state, tunnelling, an overflow). */
DEVICE int demFailed(GLOBAL const int* RESTRICT status) {
    return status[1] != 0 || status[2] != 0 || status[3] != 0;
}

#define DEM_S_FASTER 11

/** Whether the meshes at entry `entry` have turned further than the previous drift's threshold assumed. */
DEVICE int demTurnedFaster(GLOBAL const mixed4* RESTRICT meshSteps, int entry, GLOBAL const mixed* RESTRICT buildAngle,
                           GLOBAL const mixed4* RESTRICT meshFrame, mixed skin) {
    return demThreshold2(meshSteps, entry, 3, buildAngle, meshFrame, skin) < demThreshold2(meshSteps, entry, 4, buildAngle, meshFrame, skin);
}

/**
 * Whether the step of table entry `entry` rebuilds the list: the previous drift said so (status[0]), the
 * host says so (force & 1: the first list, a state set from outside), or the meshes turn faster than the
 * previous drift's threshold assumed (the rpm went up): worked out here with force & 2 (a group's first
 * step), else by the previous step's demScan (status[11]); never after a failed check.
 */
DEVICE int demBuildNow(GLOBAL const int* RESTRICT status, int force, GLOBAL const mixed4* RESTRICT meshSteps, int entry,
                       GLOBAL const mixed* RESTRICT buildAngle, GLOBAL const mixed4* RESTRICT meshFrame, mixed skin) {
    if (demFailed(status))
        return 0;
    if (status[0] != 0 || (force & 1))
        return 1;
#if NUM_MESHES > 0
    return (force & 2) ? demTurnedFaster(meshSteps, entry, buildAngle, meshFrame, skin) : status[DEM_S_FASTER];
#else
    return 0;
#endif
}

/* ------------------------------------------------------------------ integrator */

/** First half kick and drift of particle i (the CPU integrator's firstHalfKickAndDrift, term by term). */
DEVICE void demKickAndDrift(int i, GLOBAL real4* RESTRICT posq, GLOBAL real4* RESTRICT posqCorrection, GLOBAL mixed4* RESTRICT velm,
                            GLOBAL mixed4* RESTRICT spins, GLOBAL const mm_long* RESTRICT force, GLOBAL const mm_long* RESTRICT torque,
                            GLOBAL const mixed* RESTRICT invInertia, GLOBAL mixed4* RESTRICT predictedV, GLOBAL mixed4* RESTRICT predictedW,
                            GLOBAL const mixed4* RESTRICT xBuild, GLOBAL int* RESTRICT status, mixed dt, mixed3 g,
                            mixed forceInverseScale, mixed torqueInverseScale, int predicted, mixed threshold2) {
    const mixed4 vm = velm[i];
    if (vm.w == 0) {
        /* A fixed particle (mass 0, OpenMM's convention): no kick, no gravity, no spin, no drift; its
           velocity and spin are held at zero, as the CPU integrator sets them at each step call. */
        velm[i] = make_mixed4(0, 0, 0, 0);
        spins[i] = make_mixed4(0, 0, 0, 0);
        if (predicted) {
            predictedV[i] = make_mixed4(0, 0, 0, 0);
            predictedW[i] = make_mixed4(0, 0, 0, 0);
        }
        return;
    }
    const mixed3 f = demFixed3(force, i, forceInverseScale);
    const mixed3 q = demFixed3(torque, i, torqueInverseScale);
    const mixed3 a = make_mixed3(f.x * vm.w + g.x, f.y * vm.w + g.y, f.z * vm.w + g.z);
    const mixed ii = invInertia[i];
    const mixed3 alpha = make_mixed3(q.x * ii, q.y * ii, q.z * ii);
    const mixed h = 0.5 * dt;
    const mixed3 v = make_mixed3(vm.x + a.x * h, vm.y + a.y * h, vm.z + a.z * h);
    const mixed4 w0 = spins[i];
    const mixed3 w = make_mixed3(w0.x + alpha.x * h, w0.y + alpha.y * h, w0.z + alpha.z * h);
    mixed3 x = demLoadPosition(posq, posqCorrection, i);
    x = make_mixed3(x.x + v.x * dt, x.y + v.y * dt, x.z + v.z * dt);
    velm[i] = make_mixed4(v.x, v.y, v.z, vm.w);
    spins[i] = make_mixed4(w.x, w.y, w.z, 0);
    demStorePosition(posq, posqCorrection, i, x);
    if (predicted) {
        predictedV[i] = make_mixed4(v.x + a.x * h, v.y + a.y * h, v.z + a.z * h, 0);
        predictedW[i] = make_mixed4(w.x + alpha.x * h, w.y + alpha.y * h, w.z + alpha.z * h, 0);
    }
    /* The CPU engine's criterion (2 |x - x_build| >= skin, with the mesh nodes' travel; and on NaN), as a
       threshold on |x - x_build|^2 that the host computes (rebuildThreshold2). */
    const mixed4 b = xBuild[i];
    const mixed dx = x.x - b.x, dy = x.y - b.y, dz = x.z - b.z;
    if (!(dx * dx + dy * dy + dz * dz < threshold2))
        status[0] = 1;
}

KERNEL void demFirstHalfKick(GLOBAL real4* RESTRICT posq, GLOBAL real4* RESTRICT posqCorrection, GLOBAL mixed4* RESTRICT velm,
                             GLOBAL mixed4* RESTRICT spins, GLOBAL const mm_long* RESTRICT force, GLOBAL const mm_long* RESTRICT torque,
                             GLOBAL const mixed* RESTRICT invInertia, GLOBAL mixed4* RESTRICT predictedV, GLOBAL mixed4* RESTRICT predictedW,
                             GLOBAL const mixed4* RESTRICT xBuild, GLOBAL int* RESTRICT status, mixed dt, mixed gx, mixed gy, mixed gz,
                             mixed forceInverseScale, mixed torqueInverseScale, int predicted, mixed threshold2,
                             GLOBAL const mixed4* RESTRICT meshSteps, int thresholdEntry, GLOBAL const mixed* RESTRICT buildAngle,
                             GLOBAL const mixed4* RESTRICT meshFrame, mixed skin) {
    /* with a step table, the threshold for the angles of the coming evaluation (entry thresholdEntry) */
    if (thresholdEntry >= 0)
        threshold2 = demThreshold2(meshSteps, thresholdEntry, 4, buildAngle, meshFrame, skin);
    for (int i = GLOBAL_ID; i < NUM_PARTICLES; i += GLOBAL_SIZE)
        demKickAndDrift(i, posq, posqCorrection, velm, spins, force, torque, invInertia, predictedV, predictedW, xBuild, status, dt,
                        make_mixed3(gx, gy, gz), forceInverseScale, torqueInverseScale, predicted, threshold2);
}

/**
 * Second half kick; the state it leaves is kept (what the cached forces belong to) and checked.  When
 * another step follows (another = 1), the next step's first half kick and drift are taken in the same
 * pass and the forces and torques are cleared for its evaluation, as the CPU integrator does.
 */
KERNEL void demSecondHalfKick(GLOBAL real4* RESTRICT posq, GLOBAL real4* RESTRICT posqCorrection, GLOBAL mixed4* RESTRICT velm,
                              GLOBAL mixed4* RESTRICT spins, GLOBAL mm_long* RESTRICT force, GLOBAL mm_long* RESTRICT torque,
                              GLOBAL const mixed* RESTRICT invInertia, GLOBAL mixed4* RESTRICT predictedV, GLOBAL mixed4* RESTRICT predictedW,
                              GLOBAL const mixed4* RESTRICT xBuild, GLOBAL int* RESTRICT status, mixed dt, mixed gx, mixed gy, mixed gz,
                              mixed forceInverseScale, mixed torqueInverseScale, int predicted, mixed threshold2,
                              GLOBAL mixed4* RESTRICT xKept, GLOBAL mixed4* RESTRICT vKept, GLOBAL mixed4* RESTRICT wKept,
                              GLOBAL const mixed* RESTRICT maxTravel2, int another,
                              GLOBAL const mixed4* RESTRICT meshSteps, int thresholdEntry, GLOBAL const mixed* RESTRICT buildAngle,
                              GLOBAL const mixed4* RESTRICT meshFrame, mixed skin, GLOBAL mm_long* RESTRICT meshLoad,
                              GLOBAL mm_long* RESTRICT nextMeshLoad, GLOBAL mixed* RESTRICT meshLoadSum, mixed meshForceScale,
                              mixed meshTorqueScale, GLOBAL const mixed* RESTRICT stepThreshold) {
    if (status[DEM_S_HALTED] != 0)
        return;
    const mixed3 g = make_mixed3(gx, gy, gz);
    const mixed h = 0.5 * dt;
    if (thresholdEntry >= 0)   /* worked out once, by this step's demScan */
        threshold2 = stepThreshold[0];
#if NUM_MESHES > 0
    /* The step's loads on the meshes join their running sums, by one thread in a fixed order (the sums
       are the same on every run), and the buffer of the next step's loads is cleared. */
    if (GLOBAL_ID == 0)
        for (int k = 0; k < 6 * NUM_MESHES; k++) {
            meshLoadSum[k] += (mixed) meshLoad[k] / ((k % 6) < 3 ? meshForceScale : meshTorqueScale);
            nextMeshLoad[k] = 0;
        }
#endif
    for (int i = GLOBAL_ID; i < NUM_PARTICLES; i += GLOBAL_SIZE) {
        const mixed4 vm = velm[i];
        const mixed3 f = demFixed3(force, i, forceInverseScale);
        const mixed3 q = demFixed3(torque, i, torqueInverseScale);
        const int fixedParticle = vm.w == 0;   /* mass 0: held in place (demKickAndDrift) */
        mixed3 v = make_mixed3(vm.x + (f.x * vm.w + g.x) * h, vm.y + (f.y * vm.w + g.y) * h, vm.z + (f.z * vm.w + g.z) * h);
        const mixed c = invInertia[i] * 0.5 * dt;
        const mixed4 w0 = spins[i];
        mixed3 w = make_mixed3(w0.x + q.x * c, w0.y + q.y * c, w0.z + q.z * c);
        if (fixedParticle) {
            v = make_mixed3(0, 0, 0);
            w = make_mixed3(0, 0, 0);
        }
        velm[i] = make_mixed4(v.x, v.y, v.z, vm.w);
        spins[i] = make_mixed4(w.x, w.y, w.z, 0);
        const mixed3 x = demLoadPosition(posq, posqCorrection, i);
        xKept[i] = make_mixed4(x.x, x.y, x.z, 0);
        vKept[i] = make_mixed4(v.x, v.y, v.z, 0);
        if (!demFinite3(x) || !demFinite3(v) || !demFinite3(w))
            DEM_ATOMIC_MAX(&status[1], NUM_PARTICLES - i);
        if ((v.x * v.x + v.y * v.y + v.z * v.z) * dt * dt > maxTravel2[i])
            DEM_ATOMIC_MAX(&status[2], NUM_PARTICLES - i);
        if (another) {
            wKept[i] = make_mixed4(w.x, w.y, w.z, 0);
            demKickAndDrift(i, posq, posqCorrection, velm, spins, force, torque, invInertia, predictedV, predictedW, xBuild, status,
                            dt, g, forceInverseScale, torqueInverseScale, predicted, threshold2);
            for (int k = 0; k < 3; k++) {
                force[3 * i + k] = 0;
                torque[3 * i + k] = 0;
            }
        }
    }
}

/**
 * Inspection of a state set from outside: non-finite values (status[1]), the displacement since the
 * list build (status[0]) and, with compare = 1, whether it differs from the kept state (status[4]).
 */
KERNEL void demInspect(GLOBAL const real4* RESTRICT posq, GLOBAL const real4* RESTRICT posqCorrection, GLOBAL const mixed4* RESTRICT velm,
                       GLOBAL const mixed4* RESTRICT spins, GLOBAL const mixed4* RESTRICT xBuild, GLOBAL const mixed4* RESTRICT xKept,
                       GLOBAL const mixed4* RESTRICT vKept, GLOBAL int* RESTRICT status, mixed threshold2, int compare) {
    for (int i = GLOBAL_ID; i < NUM_PARTICLES; i += GLOBAL_SIZE) {
        const mixed3 x = demLoadPosition(posq, posqCorrection, i);
        const mixed4 vm = velm[i], w = spins[i];
        const mixed3 v = make_mixed3(vm.x, vm.y, vm.z);
        if (!demFinite3(x) || !demFinite3(v) || !demFinite3(make_mixed3(w.x, w.y, w.z)))
            DEM_ATOMIC_MAX(&status[1], NUM_PARTICLES - i);
        const mixed4 b = xBuild[i];
        const mixed dx = x.x - b.x, dy = x.y - b.y, dz = x.z - b.z;
        if (!(dx * dx + dy * dy + dz * dz < threshold2))
            status[0] = 1;
        if (compare) {
            const mixed4 xk = xKept[i], vk = vKept[i];
            if (x.x != xk.x || x.y != xk.y || x.z != xk.z || v.x != vk.x || v.y != vk.y || v.z != vk.z)
                status[4] = 1;
        }
    }
}

/* ------------------------------------------------------------------ pair list: hashed cells, counting sort */

DEVICE int demBucket(int cx, int cy, int cz) {
    const unsigned int h = ((unsigned int) cx * 73856093u) ^ ((unsigned int) cy * 19349663u) ^ ((unsigned int) cz * 83492791u);
    return (int) (h & (unsigned int) (NUM_BUCKETS - 1));
}

DEVICE int demCellCoordinate(mixed x, mixed inverseCellSize) {
    const mixed c = floor(x * inverseCellSize);
    return c == c && fabs(c) < (mixed) 1.0e9 ? (int) c : 0;
}

#if NUM_MESHES > 0
/* The triangles in the cells their reach covers, for the wall candidates (kernels/demWalls.cc). */
DEVICE void demBinTriangles(GLOBAL const mixed4* RESTRICT elements, GLOBAL const int* RESTRICT unbinned, mixed reach,
                            mixed inverseCellSize, GLOBAL int* RESTRICT counter, GLOBAL const int* RESTRICT start,
                            GLOBAL int* RESTRICT entries, int fillPass);
DEVICE void demTurnTriangles(GLOBAL const mixed4* RESTRICT referenceElements, GLOBAL mixed4* RESTRICT elements,
                             GLOBAL const int* RESTRICT triangleMesh, GLOBAL const mixed4* RESTRICT meshFrame,
                             GLOBAL const mixed4* RESTRICT meshSteps, int entry);
DEVICE void demFindWallCandidates(GLOBAL const real4* RESTRICT posq, GLOBAL const real4* RESTRICT posqCorrection,
                                  GLOBAL const mixed* RESTRICT radius, GLOBAL const mixed4* RESTRICT elements, mixed skin,
                                  GLOBAL int* RESTRICT candidates, GLOBAL int* RESTRICT candidateCount, GLOBAL int* RESTRICT wallCount,
                                  GLOBAL int* RESTRICT status, mixed inverseCellSize, GLOBAL const int* RESTRICT triangleStart,
                                  GLOBAL const int* RESTRICT triangleEntries, GLOBAL const int* RESTRICT unbinnedList, int numUnbinned,
                                  GLOBAL const mixed* RESTRICT bridgeReach, GLOBAL const int* RESTRICT material,
                                  GLOBAL const mixed* RESTRICT mass);
#endif

KERNEL void demCells(GLOBAL const real4* RESTRICT posq, GLOBAL const real4* RESTRICT posqCorrection, GLOBAL int* RESTRICT cellOf,
                     GLOBAL int* RESTRICT cellCount, mixed inverseCellSize, GLOBAL int* RESTRICT status, int force, int entry,
                     GLOBAL const mixed4* RESTRICT meshSteps, GLOBAL const mixed* RESTRICT buildAngle,
                     GLOBAL const mixed4* RESTRICT meshFrame, mixed skin, GLOBAL mixed4* RESTRICT elements,
                     GLOBAL const int* RESTRICT unbinned, mixed wallReach, GLOBAL int* RESTRICT triangleCount,
                     GLOBAL const mixed4* RESTRICT referenceElements, GLOBAL const int* RESTRICT triangleMesh, int turn) {
#if NUM_MESHES > 0
    /* The elements at this step's angles (each thread turns the triangles it bins below). */
    if (turn)
        demTurnTriangles(referenceElements, elements, triangleMesh, meshFrame, meshSteps, entry);
#endif
    /* The first kernel of a step: a failed check of the step before stops the steps that follow. */
    if (GLOBAL_ID == 0 && demFailed(status) && status[DEM_S_HALTED] == 0)
        status[DEM_S_HALTED] = entry + 1;
    if (!demBuildNow(status, force, meshSteps, entry, buildAngle, meshFrame, skin))
        return;
    for (int i = GLOBAL_ID; i < NUM_PARTICLES; i += GLOBAL_SIZE) {
        const mixed3 x = demLoadPosition(posq, posqCorrection, i);
        const int b = demBucket(demCellCoordinate(x.x, inverseCellSize), demCellCoordinate(x.y, inverseCellSize),
                                demCellCoordinate(x.z, inverseCellSize));
        cellOf[i] = b;
        DEM_ATOMIC_INC(&cellCount[b]);
    }
#if NUM_MESHES > 0
    demBinTriangles(elements, unbinned, wallReach, inverseCellSize, triangleCount, triangleCount, triangleCount, 0);
#endif
}

/**
 * Exclusive prefix sum of counts[0, n) into start[0, n] by one work group of SCAN_THREADS threads; counts
 * and fill are cleared for the next build (the fill's counters before the fill).
 */
DEVICE void demPrefixSum(GLOBAL int* RESTRICT counts, GLOBAL int* RESTRICT start, GLOBAL int* RESTRICT fill, int n,
                         LOCAL_ARG int* partial) {
    const int t = LOCAL_ID;
    const int chunk = (n + SCAN_THREADS - 1) / SCAN_THREADS;
    const int begin = min(t * chunk, n), end = min(begin + chunk, n);
    int sum = 0;
    for (int k = begin; k < end; k++)
        sum += counts[k];
    partial[t] = sum;
    SYNC_THREADS;
    if (t == 0) {
        int run = 0;
        for (int k = 0; k < SCAN_THREADS; k++) {
            const int v = partial[k];
            partial[k] = run;
            run += v;
        }
        start[n] = run;
    }
    SYNC_THREADS;
    int run = partial[t];
    for (int k = begin; k < end; k++) {
        start[k] = run;
        run += counts[k];
        counts[k] = 0;
        fill[k] = 0;
    }
    SYNC_THREADS;
}

/** The step's rebuild verdict, then the prefix sums of the particles' (and the triangles') bucket counts. */
KERNEL void demScan(GLOBAL int* RESTRICT counts, GLOBAL int* RESTRICT start, GLOBAL int* RESTRICT status, int force, int entry,
                    GLOBAL const mixed4* RESTRICT meshSteps, GLOBAL mixed* RESTRICT buildAngle, GLOBAL const mixed4* RESTRICT meshFrame,
                    mixed skin, GLOBAL int* RESTRICT fill, GLOBAL int* RESTRICT triangleCount, GLOBAL int* RESTRICT triangleStart,
                    GLOBAL int* RESTRICT triangleFill, int nextEntry, GLOBAL mixed* RESTRICT stepThreshold) {
    LOCAL int partial[SCAN_THREADS];
    const int t = LOCAL_ID;
    /* The step's verdict, for demFill, demNeighbors and demWallCandidates (status[6]); the drift's flag is
       consumed.  Every thread decides before thread 0 writes (the same inputs, the same answer). */
    const int build = demBuildNow(status, force, meshSteps, entry, buildAngle, meshFrame, skin);
    SYNC_THREADS;
    if (t == 0) {
        status[DEM_S_BUILDING] = build;
        if (build) {
            status[0] = 0;
            status[5]++;
            status[DEM_S_LAST_BUILD] = entry + 1;
#if NUM_MESHES > 0
            for (int m = 0; m < NUM_MESHES; m++)
                buildAngle[m] = meshSteps[2 * (entry * NUM_MESHES + m)].w;
#endif
        }
#if NUM_MESHES > 0
        /* once for the step, with the angles of this build: the threshold of this step's drift, and
           whether the next step's meshes turn faster than it assumed (read there by demBuildNow) */
        stepThreshold[0] = demThreshold2(meshSteps, entry, 5, buildAngle, meshFrame, skin);
        if (nextEntry >= 0)
            status[DEM_S_FASTER] = demTurnedFaster(meshSteps, nextEntry, buildAngle, meshFrame, skin);
#endif
    }
    if (!build)
        return;
    demPrefixSum(counts, start, fill, NUM_BUCKETS, partial);
#if NUM_MESHES > 0
    demPrefixSum(triangleCount, triangleStart, triangleFill, NUM_TRIANGLE_BUCKETS, partial);
#endif
}

KERNEL void demFill(GLOBAL const int* RESTRICT cellOf, GLOBAL const int* RESTRICT cellStart, GLOBAL int* RESTRICT cellFill,
                    GLOBAL int* RESTRICT sorted, GLOBAL const int* RESTRICT status, GLOBAL const mixed4* RESTRICT elements,
                    GLOBAL const int* RESTRICT unbinned, mixed wallReach, mixed inverseCellSize, GLOBAL int* RESTRICT triangleFill,
                    GLOBAL const int* RESTRICT triangleStart, GLOBAL int* RESTRICT triangleEntries) {
    if (status[DEM_S_BUILDING] == 0)
        return;
    for (int i = GLOBAL_ID; i < NUM_PARTICLES; i += GLOBAL_SIZE) {
        const int b = cellOf[i];
        sorted[cellStart[b] + DEM_ATOMIC_INC(&cellFill[b])] = i;
    }
#if NUM_MESHES > 0
    demBinTriangles(elements, unbinned, wallReach, inverseCellSize, triangleFill, triangleStart, triangleEntries, 1);
#endif
}

/**
 * The row of particle i: its neighbours j > i within the cutoff (and within r_i + r_j + skin), sorted,
 * with the contact history of the old list (tangential springs, liquid-bridge flags) carried over by key
 * (a binary search of j in the old row).  With liquid bridges the host passes cutoff and skin grown by the
 * largest rupture distance, as the CPU engine's list reaches.  Two fixed particles (mass 0) are never
 * listed: they cannot move into or out of contact.
 */
KERNEL void demNeighbors(GLOBAL const real4* RESTRICT posq, GLOBAL const real4* RESTRICT posqCorrection, GLOBAL const mixed* RESTRICT radius,
                         GLOBAL const int* RESTRICT cellStart, GLOBAL const int* RESTRICT sorted, mixed inverseCellSize, mixed cutoff2, mixed skin,
                         GLOBAL const int* oldNeighbors, GLOBAL const int* oldCount, GLOBAL const mixed4* oldXi,
                         GLOBAL int* RESTRICT neighbors, GLOBAL int* RESTRICT count, GLOBAL mixed4* RESTRICT xi,
                         GLOBAL mixed4* RESTRICT xBuild, GLOBAL int* RESTRICT status, int history,
                         GLOBAL int* keptNeighbors, GLOBAL int* keptCount, GLOBAL mixed4* keptXi,
                         GLOBAL const mixed* RESTRICT mass, GLOBAL const mixed4* RESTRICT elements, GLOBAL int* RESTRICT wallCandidates,
                         GLOBAL int* RESTRICT wallCandidateCount, GLOBAL int* RESTRICT wallCount, GLOBAL const int* RESTRICT triangleStart,
                         GLOBAL const int* RESTRICT triangleEntries, GLOBAL const int* RESTRICT unbinnedList, int numUnbinned,
                         GLOBAL const mixed* RESTRICT wallBridgeReach, GLOBAL const int* RESTRICT material, mixed wallSkin) {
    /* The new rows are made in (neighbors, count, xi) from the old ones and copied back over them
       (kept* are old*: each thread reads and writes its own row only), so the list the contacts read
       stays in one place whichever step rebuilt it. */
    if (status[DEM_S_BUILDING] == 0)
        return;
    for (int i = GLOBAL_ID; i < NUM_PARTICLES; i += GLOBAL_SIZE) {
        const mixed3 x = demLoadPosition(posq, posqCorrection, i);
        const mixed ri = radius[i];
        const int fixedI = mass[i] == 0;
        const int cx = demCellCoordinate(x.x, inverseCellSize), cy = demCellCoordinate(x.y, inverseCellSize),
                  cz = demCellCoordinate(x.z, inverseCellSize);
        GLOBAL int* row = &neighbors[i * MAX_NEIGHBORS];
        int n = 0;
        int visited[27];
        int numVisited = 0;
        for (int ox = -1; ox <= 1; ox++)
            for (int oy = -1; oy <= 1; oy++)
                for (int oz = -1; oz <= 1; oz++) {
                    const int b = demBucket(cx + ox, cy + oy, cz + oz);
                    /* two cells may share a bucket: visit each bucket once */
                    int seen = 0;
                    for (int k = 0; k < numVisited; k++)
                        seen |= visited[k] == b;
                    if (seen)
                        continue;
                    visited[numVisited++] = b;
                    for (int k = cellStart[b]; k < cellStart[b + 1]; k++) {
                        const int j = sorted[k];
                        if (j <= i || (fixedI && mass[j] == 0))
                            continue;
                        const mixed3 y = demLoadPosition(posq, posqCorrection, j);
                        const mixed dx = x.x - y.x, dy = x.y - y.y, dz = x.z - y.z;
                        const mixed d2 = dx * dx + dy * dy + dz * dz;
                        const mixed reach = ri + radius[j] + skin;
                        if (d2 < fmin(cutoff2, reach * reach)) {
                            if (n < MAX_NEIGHBORS)
                                row[n] = j;
                            n++;
                        }
                    }
                }
        if (n > MAX_NEIGHBORS) {
            DEM_ATOMIC_OR(&status[3], 2);
            n = MAX_NEIGHBORS;
        }
        /* insertion sort: rows are short */
        for (int k = 1; k < n; k++) {
            const int v = row[k];
            int m = k - 1;
            while (m >= 0 && row[m] > v) {
                row[m + 1] = row[m];
                m--;
            }
            row[m + 1] = v;
        }
        count[i] = n;
        xBuild[i] = make_mixed4(x.x, x.y, x.z, 0);
        if (history) {
            GLOBAL const int* old = &oldNeighbors[i * MAX_NEIGHBORS];
            const int oldN = oldCount[i];
            for (int k = 0; k < n; k++) {
                const int j = row[k];
                int lo = 0, hi = oldN;
                while (lo < hi) {
                    const int mid = (lo + hi) / 2;
                    if (old[mid] < j)
                        lo = mid + 1;
                    else
                        hi = mid;
                }
                /* xi.w holds the entry's flags (demEntryFlags): its spring is valid, a liquid bridge joins the pair */
                xi[i * MAX_NEIGHBORS + k] = lo < oldN && old[lo] == j ? oldXi[i * MAX_NEIGHBORS + lo] : make_mixed4(0, 0, 0, 0);
            }
        }
        for (int k = 0; k < n; k++) {
            keptNeighbors[i * MAX_NEIGHBORS + k] = row[k];
            keptXi[i * MAX_NEIGHBORS + k] = history ? xi[i * MAX_NEIGHBORS + k] : make_mixed4(0, 0, 0, 0);
        }
        keptCount[i] = n;
    }
#if NUM_MESHES > 0
    /* and, in the same launch, each particle's wall candidates (kernels/demWalls.cc) */
    demFindWallCandidates(posq, posqCorrection, radius, elements, wallSkin, wallCandidates, wallCandidateCount, wallCount, status,
                          inverseCellSize, triangleStart, triangleEntries, unbinnedList, numUnbinned, wallBridgeReach, material, mass);
#endif
}

/* ------------------------------------------------------------------ pair contacts */

DEVICE DemContactParameters demLaw(GLOBAL const mixed* RESTRICT laws, int index) {
    GLOBAL const mixed* l = &laws[index * LAW_FIELDS];
    DemContactParameters p;
    p.normalLaw = (int) l[0];
    p.dampingLaw = (int) l[1];
    p.tangentialLaw = (int) l[2];
    p.rollingLaw = (int) l[3];
    p.stiffness = l[4];
    p.tangentialStiffness = l[5];
    p.tangentialDampingRatio = l[6];
    p.youngsModulus = l[7];
    p.shearModulus = l[8];
    p.restitution = l[9];
    p.zeta = l[10];
    p.friction = l[11];
    p.rollingFriction = l[12];
    p.includeNormalSpring = (int) l[13];
    p.cohesionLaw = (int) l[14];
    p.bridgeVolume = l[15];
    p.bridgeForceScale = l[16];
    p.ruptureDistance = l[17];
    p.bridgeViscosity = l[18];
    p.minimumSeparationRatio = l[19];
    return p;
}

/* The flags of a pair-list entry, kept in the w of its spring (contact history, carried with it across
   list rebuilds and checkpoints): bit 0, the spring is valid (the particles touched at the last committed
   step); bit 1, a liquid bridge joins them (formed at a touch, held until the gap exceeds the rupture
   distance).  A dry scene only ever stores 0 or 1. */
#define DEM_ENTRY_SPRING 1
#define DEM_ENTRY_BRIDGE 2

DEVICE int demEntryFlags(mixed4 stored) {
    return (int) stored.w;
}

DEVICE DemContactOutput demNoContact() {
    DemContactOutput r;
    r.forceOnI = make_mixed3(0, 0, 0);
    r.torqueOnI = make_mixed3(0, 0, 0);
    r.torqueOnJ = make_mixed3(0, 0, 0);
    r.normalForce = 0;
    r.energy = 0;
    r.normalDamping = r.tangentialDamping = r.sliding = r.rolling = 0;
    return r;
}

#ifdef DEM_CUSTOM_NORMAL_LAW
/* The user's normal law (DemForce::setNormalLaw): the whole normal force from delta, ddelta (positive
   approaching), R*, E*, G*, m*, e and beta, as the CPU engine's normalLawVariables gives them.  The body is
   the Lepton expression made into code by OpenMM's ExpressionUtilities when the program is compiled
   (CommonDemEngine::customNormalLawSource), every constant and temporary in double precision. */
DEVICE mixed demCustomNormalLaw(const DemContactParameters* p, const DemContactInput* in) {
    const double lawDelta = in->overlap;
    const double lawDdelta = -demDot(in->dampingVelocity, in->normal);
    const double lawRadius = in->effectiveRadius;
    const double lawYoungs = p->youngsModulus;
    const double lawShear = p->shearModulus;
    const double lawMass = in->effectiveMass;
    const double lawRestitution = p->restitution;
    const double lawBeta = -p->zeta;
    double lawForce = 0;
    DEM_CUSTOM_NORMAL_LAW_CODE
    return lawForce;
}
#endif

/**
 * One contact by the scene's laws (the CPU engine's evaluateContact): the built-in normal laws of
 * ContactLawSource.h, or the user's law as the whole normal force (no dashpot; the Coulomb and rolling
 * limits use its compressive value).  A user's law that gives NaN sets bit 32 of status[3]; the first
 * contact to set it writes its inputs to lawFault (delta, ddelta, R, E, G, m, e, beta), for the error.
 */
DEVICE DemContactOutput demContact(const DemContactParameters* p, const DemContactInput* in, mixed3* xi, mixed historyDt,
                                   mixed guardDt, GLOBAL int* RESTRICT status, GLOBAL mixed* RESTRICT lawFault) {
#ifdef DEM_CUSTOM_NORMAL_LAW
    if (p->normalLaw == DEM_NORMAL_CUSTOM) {
        const DemContactOutput r = demEvaluateContactWith(p, in, demCustomNormalLaw(p, in), 0, 0, xi, historyDt, guardDt);
        if (r.normalForce != r.normalForce && (DEM_ATOMIC_OR(&status[3], 32) & 32) == 0) {
            lawFault[0] = in->overlap;
            lawFault[1] = -demDot(in->dampingVelocity, in->normal);
            lawFault[2] = in->effectiveRadius;
            lawFault[3] = p->youngsModulus;
            lawFault[4] = p->shearModulus;
            lawFault[5] = in->effectiveMass;
            lawFault[6] = p->restitution;
            lawFault[7] = -p->zeta;
        }
        return r;
    }
#endif
    return demEvaluateContact(p, in, xi, historyDt, guardDt);
}

DEVICE mixed3 demSpinAt(GLOBAL const mixed4* RESTRICT w, int i) {
    const mixed4 a = w[i];
    return make_mixed3(a.x, a.y, a.z);
}

/**
 * One thread per row (particle i): the contacts with its neighbours j > i, the CPU engine's pair loop
 * term by term.  The force and torque on i are summed in the thread and added once; those on j are added
 * per contact.  Both go to 64-bit fixed-point buffers, so the sums do not depend on the order in which
 * threads add them.  Energy, contact count and largest overlap are per row (written by one thread);
 * with accumulate = 1 the dissipated energies are added to per-row running sums.
 *
 * wet = 1 (a scene with liquid bridges, DemPairContacts.cpp's wet branch): an entry is evaluated while its
 * particles touch or a bridge joins them; the in-step evaluation (historyDt > 0) updates the bridge flags
 * in place, as it does the springs.  The bridge's pull is added to the contact's force and its work to
 * rowBridgeWork (capillary, viscous); rowBridges counts the bridges of the row, touching or across a gap.
 * A fixed particle (mass 0) is infinitely heavy, as a wall: m* is then the other particle's mass.
 */
KERNEL void demPairForces(GLOBAL const real4* RESTRICT posq, GLOBAL const real4* RESTRICT posqCorrection,
                          GLOBAL const mixed4* RESTRICT vHistory, GLOBAL const mixed4* RESTRICT vDamping,
                          GLOBAL const mixed4* RESTRICT wHistory, GLOBAL const mixed4* RESTRICT wDamping,
                          GLOBAL const mixed* RESTRICT radius, GLOBAL const mixed* RESTRICT mass, GLOBAL const mixed* RESTRICT invInertia,
                          GLOBAL const int* RESTRICT material, GLOBAL const mixed* RESTRICT laws,
                          GLOBAL const int* RESTRICT neighbors, GLOBAL const int* RESTRICT count, GLOBAL mixed4* RESTRICT xiStore,
                          GLOBAL mm_long* RESTRICT force, GLOBAL mm_long* RESTRICT torque,
                          GLOBAL mixed* RESTRICT rowEnergy, GLOBAL mixed* RESTRICT rowDissipation, GLOBAL int* RESTRICT rowContacts,
                          GLOBAL mixed* RESTRICT rowMaxOverlap, GLOBAL int* RESTRICT status,
                          mixed historyDt, mixed guardDt, mixed forceScale, mixed torqueScale, int history, int advance, int hasSpins,
                          int hasDampingSpins, int wet, GLOBAL mixed* RESTRICT rowBridgeWork, GLOBAL int* RESTRICT rowBridges,
                          GLOBAL mixed* RESTRICT lawFault) {
    if (status[DEM_S_HALTED] != 0)
        return;
    const int advanceBridges = wet && historyDt > 0;
    for (int i = GLOBAL_ID; i < NUM_PARTICLES; i += GLOBAL_SIZE) {
        const mixed3 xi0 = demLoadPosition(posq, posqCorrection, i);
        const mixed ri = radius[i], mi = mass[i];
        const int n = count[i];
        mixed3 fi = make_mixed3(0, 0, 0), ti = make_mixed3(0, 0, 0);
        mixed energy = 0, normalDamping = 0, tangentialDamping = 0, sliding = 0, rolling = 0, maxOverlap = 0;
        mixed capillary = 0, bridgeViscous = 0;
        int contacts = 0, bridges = 0;
        for (int k = 0; k < n; k++) {
            const int e = i * MAX_NEIGHBORS + k;
            const int j = neighbors[e];
            const mixed rj = radius[j];
            const mixed3 y = demLoadPosition(posq, posqCorrection, j);
            const mixed3 dx = make_mixed3(xi0.x - y.x, xi0.y - y.y, xi0.z - y.z);
            const mixed d2 = dx.x * dx.x + dx.y * dx.y + dx.z * dx.z, sumR = ri + rj;
            const int touching = d2 < sumR * sumR;
            int joined = 0;
            if (wet) {
                /* the committed bridge holds while the gap is within the rupture distance; a touch forms one */
                const mixed rupture = laws[(material[i] * NUM_MATERIALS + material[j]) * LAW_FIELDS + 17];
                const mixed reach = sumR + rupture;
                joined = rupture > 0 && (touching || ((demEntryFlags(xiStore[e]) & DEM_ENTRY_BRIDGE) && d2 <= reach * reach));
            }
            if (!touching && !joined) {
                if (advance || advanceBridges)
                    xiStore[e] = make_mixed4(0, 0, 0, 0);
                continue;
            }
            const mixed d = sqrt(d2), inverseD = 1 / d;
            DemContactInput s;
            s.normal = make_mixed3(dx.x * inverseD, dx.y * inverseD, dx.z * inverseD);
            s.overlap = sumR - d;
            s.armI = 0.5 * (d2 + ri * ri - rj * rj) * inverseD;
            s.armJ = d - s.armI;
            const mixed mj = mass[j];
            s.effectiveMass = mi == 0 || mj == 0 ? mi + mj : mi * mj / (mi + mj);
            s.effectiveRadius = ri * rj / sumR;
            s.circleDistance = d;
            s.radiusI = ri;
            s.radiusJ = rj;
            s.rollingInverseInertia = invInertia[i] + invInertia[j];
            const mixed3 nrm = s.normal;
            const mixed4 vhi = vHistory[i], vhj = vHistory[j], vdi = vDamping[i], vdj = vDamping[j];
            s.historyVelocity = make_mixed3(vhi.x - vhj.x, vhi.y - vhj.y, vhi.z - vhj.z);
            s.dampingVelocity = make_mixed3(vdi.x - vdj.x, vdi.y - vdj.y, vdi.z - vdj.z);
            s.relativeSpin = make_mixed3(0, 0, 0);
            if (hasSpins) {
                const mixed3 wi = demSpinAt(wHistory, i), wj = demSpinAt(wHistory, j);
                s.historyVelocity = demSub(demAdd(s.historyVelocity, demCross(wi, demScale(nrm, -s.armI))), demCross(wj, demScale(nrm, s.armJ)));
            }
            if (hasDampingSpins) {
                const mixed3 wi = demSpinAt(wDamping, i), wj = demSpinAt(wDamping, j);
                s.dampingVelocity = demSub(demAdd(s.dampingVelocity, demCross(wi, demScale(nrm, -s.armI))), demCross(wj, demScale(nrm, s.armJ)));
                s.relativeSpin = demSub(wi, wj);
            }
            const DemContactParameters p = demLaw(laws, material[i] * NUM_MATERIALS + material[j]);
            mixed3 xi = make_mixed3(0, 0, 0);
            if (history) {
                const mixed4 stored = xiStore[e];
                if (demEntryFlags(stored) & DEM_ENTRY_SPRING)
                    xi = make_mixed3(stored.x, stored.y, stored.z);
            }
            DemContactOutput r = touching ? demContact(&p, &s, &xi, historyDt, guardDt, status, lawFault) : demNoContact();
            if (joined) {
                const DemBridgeOutput b = demEvaluateBridge(&p, &s, historyDt);
                r.forceOnI = demAdd(r.forceOnI, demScale(s.normal, b.normalForce));
                capillary += b.capillaryWork;
                bridgeViscous += b.viscousWork;
                bridges++;
            }
            /* the spring ends with the contact; a bridge across a gap keeps only its flag */
            if (advance || advanceBridges)
                xiStore[e] = touching && history ? make_mixed4(xi.x, xi.y, xi.z, DEM_ENTRY_SPRING + (joined ? DEM_ENTRY_BRIDGE : 0))
                                                 : make_mixed4(0, 0, 0, joined ? DEM_ENTRY_BRIDGE : 0);
            fi = demAdd(fi, r.forceOnI);
            ti = demAdd(ti, r.torqueOnI);
            demAddFixed3(force, j, demNeg(r.forceOnI), forceScale, status);
            demAddFixed3(torque, j, r.torqueOnJ, torqueScale, status);
            energy += r.energy;
            normalDamping += r.normalDamping;
            tangentialDamping += r.tangentialDamping;
            sliding += r.sliding;
            rolling += r.rolling;
            maxOverlap = fmax(maxOverlap, s.overlap);
            contacts += touching;
        }
        if (contacts + bridges > 0) {
            demAddFixed3(force, i, fi, forceScale, status);
            demAddFixed3(torque, i, ti, torqueScale, status);
        }
        rowEnergy[i] = energy;
        rowContacts[i] = contacts;
        rowMaxOverlap[i] = maxOverlap;
        if (historyDt > 0) {
            rowDissipation[4 * i] += normalDamping;
            rowDissipation[4 * i + 1] += tangentialDamping;
            rowDissipation[4 * i + 2] += sliding;
            rowDissipation[4 * i + 3] += rolling;
        }
        if (wet) {
            rowBridges[i] = bridges;
            if (historyDt > 0) {
                rowBridgeWork[2 * i] += capillary;
                rowBridgeWork[2 * i + 1] += bridgeViscous;
            }
        }
    }
}

/** Add this engine's forces to the Context's (OpenMM's fixed point, 2^32 per kJ/mol/nm). */
KERNEL void demAddToContext(GLOBAL const mm_long* RESTRICT force, GLOBAL mm_long* RESTRICT contextForce, mixed forceInverseScale,
                            GLOBAL int* RESTRICT status) {
    for (int i = GLOBAL_ID; i < NUM_PARTICLES; i += GLOBAL_SIZE)
        for (int k = 0; k < 3; k++)
            contextForce[i + k * DEM_PADDED_ATOMS] += demToFixed((mixed) force[3 * i + k] * forceInverseScale, (mixed) 0x100000000, status, 4);
}
