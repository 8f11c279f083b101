/*
 * Triangle-mesh walls on the device: the element geometry of the finite wall method and the contact
 * search with its seam rules, term by term as the CPU engine's TriangleGeometry.h and DemWallContacts.cpp
 * (C++ over Vec3 there, so written again here in the common compute language), and the mesh motion of
 * DemMeshes.cpp.
 *
 * An element is 11 mixed4 in `elements` (normal, reference, node[3], side[3], edgeNormal[3]); triangles of
 * all meshes are numbered in (mesh, triangle) order.  Defines: NUM_TRIANGLES, NUM_MESHES,
 * MAX_WALL_CANDIDATES, MAX_WALL_CONTACTS (springs kept per particle, as the CPU's MaxWallContacts),
 * MAX_FOUND (contacts of one particle in one evaluation).
 */

#define DEM_ELEMENT_SIZE 11

/** The bucket of a cell for the triangles: demBucket's hash over NUM_TRIANGLE_BUCKETS buckets. */
DEVICE int demTriangleBucket(int cx, int cy, int cz) {
    const unsigned int h = ((unsigned int) cx * 73856093u) ^ ((unsigned int) cy * 19349663u) ^ ((unsigned int) cz * 83492791u);
    return (int) (h & (unsigned int) (NUM_TRIANGLE_BUCKETS - 1));
}

DEVICE mixed3 demElementVector(GLOBAL const mixed4* RESTRICT elements, int t, int k) {
    const mixed4 v = elements[t * DEM_ELEMENT_SIZE + k];
    return make_mixed3(v.x, v.y, v.z);
}

#define DEM_E_NORMAL 0
#define DEM_E_REFERENCE 1
#define DEM_E_NODE 2
#define DEM_E_SIDE 5
#define DEM_E_EDGE_NORMAL 8

DEVICE mixed demPlaneDistance(GLOBAL const mixed4* RESTRICT el, int t, mixed3 p) {
    return demDot(demSub(p, demElementVector(el, t, DEM_E_REFERENCE)), demElementVector(el, t, DEM_E_NORMAL));
}

/* Feature numbers as TriangleGeometry::Feature. */
#define DEM_FACE 0
#define DEM_EDGE0 1
#define DEM_VERTEX0 4

/** Closest point of triangle t to p and the feature it lies on (TriangleGeometry::closestPoint). */
DEVICE mixed3 demClosestPoint(GLOBAL const mixed4* RESTRICT el, int t, mixed3 p, int* feature) {
    const mixed3 a = demElementVector(el, t, DEM_E_NODE), b = demElementVector(el, t, DEM_E_NODE + 1),
                 c = demElementVector(el, t, DEM_E_NODE + 2);
    if (demDot(demSub(p, a), demElementVector(el, t, DEM_E_EDGE_NORMAL)) <= 0 &&
        demDot(demSub(p, b), demElementVector(el, t, DEM_E_EDGE_NORMAL + 1)) <= 0 &&
        demDot(demSub(p, c), demElementVector(el, t, DEM_E_EDGE_NORMAL + 2)) <= 0) {
        *feature = DEM_FACE;
        return demSub(p, demScale(demElementVector(el, t, DEM_E_NORMAL), demPlaneDistance(el, t, p)));
    }
    const mixed3 ab = demSub(b, a), ac = demSub(c, a), ap = demSub(p, a);
    const mixed d1 = demDot(ab, ap), d2 = demDot(ac, ap);
    if (d1 <= 0 && d2 <= 0) { *feature = DEM_VERTEX0; return a; }
    const mixed3 bp = demSub(p, b);
    const mixed d3 = demDot(ab, bp), d4 = demDot(ac, bp);
    if (d3 >= 0 && d4 <= d3) { *feature = DEM_VERTEX0 + 1; return b; }
    const mixed vc = d1 * d4 - d3 * d2;
    if (vc <= 0 && d1 >= 0 && d3 <= 0) {
        *feature = DEM_EDGE0;
        return demAdd(a, demScale(ab, d1 / (d1 - d3)));
    }
    const mixed3 cp = demSub(p, c);
    const mixed d5 = demDot(ab, cp), d6 = demDot(ac, cp);
    if (d6 >= 0 && d5 <= d6) { *feature = DEM_VERTEX0 + 2; return c; }
    const mixed vb = d5 * d2 - d1 * d6;
    if (vb <= 0 && d2 >= 0 && d6 <= 0) {
        *feature = DEM_EDGE0 + 2;
        return demAdd(a, demScale(ac, d2 / (d2 - d6)));
    }
    const mixed va = d3 * d6 - d5 * d4;
    if (va <= 0 && (d4 - d3) >= 0 && (d5 - d6) >= 0) {
        *feature = DEM_EDGE0 + 1;
        return demAdd(b, demScale(demSub(c, b), (d4 - d3) / ((d4 - d3) + (d5 - d6))));
    }
    *feature = DEM_FACE;
    const mixed denom = 1 / (va + vb + vc);
    return demAdd(demAdd(a, demScale(ab, vb * denom)), demScale(ac, vc * denom));
}

DEVICE mixed demClosestDistanceSquared(GLOBAL const mixed4* RESTRICT el, int t, mixed3 p) {
    int f;
    const mixed3 d = demSub(p, demClosestPoint(el, t, p, &f));
    return demDot(d, d);
}

/** Turn the elements of the rotating meshes to their current angle (DemEngine::rotateMeshElements). */
DEVICE void demTurnElement(int t, GLOBAL const mixed4* RESTRICT referenceElements, GLOBAL mixed4* RESTRICT elements,
                           GLOBAL const int* RESTRICT triangleMesh, GLOBAL const mixed4* RESTRICT meshFrame,
                           GLOBAL const mixed4* RESTRICT meshMotion, int motionOffset, int motionStride) {
    /* meshMotion: the step table (demThreshold2), entry motionOffset / (2 NUM_MESHES), stride 2 */
    {
        const int m = triangleMesh[t];
        const mixed4 motion = meshMotion[motionOffset + motionStride * m];   /* (cos, -sin, turn?, angle) */
        if (motion.z == 0)
            return;
        const mixed4 o4 = meshFrame[2 * m], a4 = meshFrame[2 * m + 1];
        const mixed3 o = make_mixed3(o4.x, o4.y, o4.z), a = make_mixed3(a4.x, a4.y, a4.z);
        const mixed c = motion.x, s = motion.y;
        for (int k = 0; k < DEM_ELEMENT_SIZE; k++) {
            const mixed4 r = referenceElements[t * DEM_ELEMENT_SIZE + k];
            const int isPoint = k == DEM_E_REFERENCE || (k >= DEM_E_NODE && k < DEM_E_SIDE);
            const mixed3 d = isPoint ? demSub(make_mixed3(r.x, r.y, r.z), o) : make_mixed3(r.x, r.y, r.z);
            mixed3 v = demAdd(demAdd(demScale(d, c), demScale(demCross(a, d), s)), demScale(a, demDot(a, d) * (1 - c)));
            if (isPoint)
                v = demAdd(o, v);
            elements[t * DEM_ELEMENT_SIZE + k] = make_mixed4(v.x, v.y, v.z, 0);
        }
    }
}

/** The elements of the rotating meshes at the angles of table entry `entry` (the triangles of this thread;
 * demCells turns them at every step, before binning them: DemEngine::rotateMeshElements). */
DEVICE void demTurnTriangles(GLOBAL const mixed4* RESTRICT referenceElements, GLOBAL mixed4* RESTRICT elements,
                             GLOBAL const int* RESTRICT triangleMesh, GLOBAL const mixed4* RESTRICT meshFrame,
                             GLOBAL const mixed4* RESTRICT meshSteps, int entry) {
    for (int t = GLOBAL_ID; t < NUM_TRIANGLES; t += GLOBAL_SIZE)
        demTurnElement(t, referenceElements, elements, triangleMesh, meshFrame, meshSteps, 2 * entry * NUM_MESHES, 2);
}

/**
 * The triangles in the hashed cells (demBucket's hash, NUM_TRIANGLE_BUCKETS buckets) of the pair list's
 * grid that their bounding box, grown by `reach` (r_max + skin), overlaps: a particle within reach of a
 * triangle is in one of them.  fillPass 0 counts the entries of each bucket (counter: the counts),
 * 1 writes them (counter: the fill counters, at start).  Triangles too large for cells are unbinned
 * (every particle tests them).
 */
DEVICE void demBinTriangles(GLOBAL const mixed4* RESTRICT elements, GLOBAL const int* RESTRICT unbinned, mixed reach,
                            mixed inverseCellSize, GLOBAL int* RESTRICT counter, GLOBAL const int* RESTRICT start,
                            GLOBAL int* RESTRICT entries, int fillPass) {
    for (int t = GLOBAL_ID; t < NUM_TRIANGLES; t += GLOBAL_SIZE) {
        if (unbinned[t])
            continue;
        const mixed3 a = demElementVector(elements, t, DEM_E_NODE), b = demElementVector(elements, t, DEM_E_NODE + 1),
                     c = demElementVector(elements, t, DEM_E_NODE + 2);
        const int x0 = demCellCoordinate(fmin(a.x, fmin(b.x, c.x)) - reach, inverseCellSize);
        const int x1 = demCellCoordinate(fmax(a.x, fmax(b.x, c.x)) + reach, inverseCellSize);
        const int y0 = demCellCoordinate(fmin(a.y, fmin(b.y, c.y)) - reach, inverseCellSize);
        const int y1 = demCellCoordinate(fmax(a.y, fmax(b.y, c.y)) + reach, inverseCellSize);
        const int z0 = demCellCoordinate(fmin(a.z, fmin(b.z, c.z)) - reach, inverseCellSize);
        const int z1 = demCellCoordinate(fmax(a.z, fmax(b.z, c.z)) + reach, inverseCellSize);
        for (int cx = x0; cx <= x1; cx++)
            for (int cy = y0; cy <= y1; cy++)
                for (int cz = z0; cz <= z1; cz++) {
                    const int k = demTriangleBucket(cx, cy, cz);
                    if (fillPass)
                        entries[start[k] + DEM_ATOMIC_INC(&counter[k])] = t;
                    else
                        DEM_ATOMIC_INC(&counter[k]);
                }
    }
}

/** Triangle t as a candidate of a particle at x with reach `reach`, kept sorted and without repeats. */
DEVICE void demAddCandidate(int t, mixed3 x, mixed reach, GLOBAL const mixed4* RESTRICT elements, GLOBAL int* RESTRICT row, int* n) {
    if (fabs(demPlaneDistance(elements, t, x)) >= reach || !(demClosestDistanceSquared(elements, t, x) < reach * reach))
        return;
    const int kept = min(*n, MAX_WALL_CANDIDATES);
    int k = kept;
    while (k > 0 && row[k - 1] > t)
        k--;
    if (k > 0 && row[k - 1] == t)
        return;   /* the same triangle seen again: a bucket holds it once per cell hashed there */
    for (int m = min(kept, MAX_WALL_CANDIDATES - 1); m > k; m--)
        row[m] = row[m - 1];
    if (k < MAX_WALL_CANDIDATES)
        row[k] = t;
    (*n)++;
}

/**
 * The wall candidates of each particle: every triangle within r_i + skin (+ the rupture distance of its
 * material's wall bridges, bridgeReach), in (mesh, triangle) order, from the triangles binned in its cell
 * and the unbinned ones (done at list builds only).  A particle without candidates drops its springs; a
 * fixed particle (mass 0) has none.
 */
DEVICE void demFindWallCandidates(GLOBAL const real4* RESTRICT posq, GLOBAL const real4* RESTRICT posqCorrection,
                                  GLOBAL const mixed* RESTRICT radius, GLOBAL const mixed4* RESTRICT elements, mixed skin,
                                  GLOBAL int* RESTRICT candidates, GLOBAL int* RESTRICT candidateCount, GLOBAL int* RESTRICT wallCount,
                                  GLOBAL int* RESTRICT status, mixed inverseCellSize, GLOBAL const int* RESTRICT triangleStart,
                                  GLOBAL const int* RESTRICT triangleEntries, GLOBAL const int* RESTRICT unbinnedList, int numUnbinned,
                                  GLOBAL const mixed* RESTRICT bridgeReach, GLOBAL const int* RESTRICT material,
                                  GLOBAL const mixed* RESTRICT mass) {
    for (int i = GLOBAL_ID; i < NUM_PARTICLES; i += GLOBAL_SIZE) {
        const mixed3 x = demLoadPosition(posq, posqCorrection, i);
        const mixed reach = radius[i] + skin + bridgeReach[material[i]];
        GLOBAL int* row = &candidates[i * MAX_WALL_CANDIDATES];
        int n = 0;
        const int k = demTriangleBucket(demCellCoordinate(x.x, inverseCellSize), demCellCoordinate(x.y, inverseCellSize),
                                        demCellCoordinate(x.z, inverseCellSize));
        if (mass[i] != 0) {   /* a fixed particle never moves against a wall */
            for (int e = triangleStart[k]; e < triangleStart[k + 1]; e++)
                demAddCandidate(triangleEntries[e], x, reach, elements, row, &n);
            for (int u = 0; u < numUnbinned; u++)
                demAddCandidate(unbinnedList[u], x, reach, elements, row, &n);
        }
        if (n > MAX_WALL_CANDIDATES) {
            DEM_ATOMIC_OR(&status[3], 8);
            n = MAX_WALL_CANDIDATES;
        }
        candidateCount[i] = n;
        if (n == 0)
            wallCount[i] = 0;
    }
}

typedef struct {
    int triangle, feature;
    mixed3 point;
    mixed distance2;
} DemWallCandidate;

/**
 * The wall contacts of particle i (DemEngine::findWallContacts: the planar test, the closest feature, the
 * seam rules for edges and vertices, and the merging of one contact point seen through two elements).
 * Returns their number; *dropped counts the contacts dropped as duplicates on connected parallel elements.
 */
DEVICE int demFindWallContacts(int i, mixed3 x, mixed radius, mixed r, GLOBAL const mixed4* RESTRICT el, GLOBAL const int* RESTRICT candidates,
                               int numCandidates, GLOBAL const int* RESTRICT triangleMesh, GLOBAL const int* RESTRICT triangleVertices,
                               GLOBAL const int* RESTRICT edgeNeighbor, GLOBAL const int* RESTRICT fanStart,
                               GLOBAL const int* RESTRICT fan, DemWallCandidate* found, int* dropped, GLOBAL int* RESTRICT status) {
    /* r: the reach (the radius, or with wall bridges the radius + the rupture distance); the tolerances
       scale with the radius, as the CPU engine's */
    const mixed r2 = r * r, tol2 = 1e-14 * radius * radius;
    const mixed parallelCosine = 1 - 1.5e-7;
    int count = 0;
    for (int c = 0; c < numCandidates; c++) {
        const int t = candidates[i * MAX_WALL_CANDIDATES + c];
        if (fabs(demPlaneDistance(el, t, x)) >= r)
            continue;
        int feature;
        const mixed3 q = demClosestPoint(el, t, x, &feature);
        const mixed3 dq = demSub(x, q);
        const mixed D = demDot(dq, dq);
        if (D >= r2)
            continue;
        const mixed3 normal = demElementVector(el, t, DEM_E_NORMAL);
        int closerNeighbor = 0, parallel = 0;
        if (feature >= DEM_EDGE0 && feature < DEM_VERTEX0) {
            const int other = edgeNeighbor[3 * t + (feature - DEM_EDGE0)];
            if (other >= 0 && demClosestDistanceSquared(el, other, x) < D - tol2) {
                closerNeighbor = 1;
                parallel = fabs(demDot(demElementVector(el, other, DEM_E_NORMAL), normal)) > parallelCosine;
            }
        }
        else if (feature >= DEM_VERTEX0) {
            const int vertex = triangleVertices[3 * t + (feature - DEM_VERTEX0)];
            for (int f = fanStart[vertex]; f < fanStart[vertex + 1] && !closerNeighbor; f++)
                if (fan[f] != t && demClosestDistanceSquared(el, fan[f], x) < D - tol2) {
                    closerNeighbor = 1;
                    parallel = fabs(demDot(demElementVector(el, fan[f], DEM_E_NORMAL), normal)) > parallelCosine;
                }
        }
        if (closerNeighbor) {
            if (parallel)
                (*dropped)++;
            continue;
        }
        int merged = 0;
        for (int k = 0; k < count && !merged; k++)
            if (triangleMesh[found[k].triangle] == triangleMesh[t]) {
                const mixed3 dp = demSub(found[k].point, q);
                if (demDot(dp, dp) <= tol2) {
                    if (fabs(demDot(demElementVector(el, found[k].triangle, DEM_E_NORMAL), normal)) > parallelCosine)
                        (*dropped)++;
                    if (D < found[k].distance2 || (D == found[k].distance2 && t < found[k].triangle)) {
                        found[k].triangle = t;
                        found[k].feature = feature;
                        found[k].point = q;
                        found[k].distance2 = D;
                    }
                    merged = 1;
                }
            }
        if (!merged) {
            if (count < MAX_FOUND) {
                found[count].triangle = t;
                found[count].feature = feature;
                found[count].point = q;
                found[count].distance2 = D;
                count++;
            }
            else
                DEM_ATOMIC_OR(&status[3], 16);
        }
    }
    return count;
}

/**
 * Wall contacts of each particle (DemEngine::computeWalls): forces and torques on the particle, the loads
 * on the meshes (64-bit fixed point, per mesh: force, then torque about the mesh's rotation origin), and
 * the springs, matched from the committed ones (`oldA/oldB`, `wallCount`) into the trial ones.
 * Spring k of particle i: A = (normal, mesh), B = (xi, triangle), the triangle stored as -(t + 1) when a
 * liquid bridge joins the particle to the mesh there (demSlotTriangle, demSlotBridged).
 *
 * wet = 1 (wall bridges, DemWallContacts.cpp's wet branch): contacts are searched within the radius +
 * the rupture distance of the particle's material (bridgeReach); one beyond the radius is kept only as a
 * bridge whose committed slot (matched as the spring is: passed between elements) holds one and whose gap
 * is within the rupture distance.  A fixed particle has no candidates (demWallCandidates).
 */
DEVICE int demSlotTriangle(mixed4 b) {
    const int t = (int) b.w;
    return t >= 0 ? t : -t - 1;
}

DEVICE int demSlotBridged(mixed4 b) {
    return b.w < 0;
}

KERNEL void demWallForces(GLOBAL const real4* RESTRICT posq, GLOBAL const real4* RESTRICT posqCorrection,
                          GLOBAL const mixed4* RESTRICT vHistory, GLOBAL const mixed4* RESTRICT vDamping,
                          GLOBAL const mixed4* RESTRICT wHistory, GLOBAL const mixed4* RESTRICT wDamping,
                          GLOBAL const mixed* RESTRICT radius, GLOBAL const mixed* RESTRICT mass, GLOBAL const mixed* RESTRICT invInertia,
                          GLOBAL const int* RESTRICT material, GLOBAL const mixed* RESTRICT wallLaws,
                          GLOBAL const mixed4* RESTRICT el, GLOBAL const int* RESTRICT triangleMesh,
                          GLOBAL const int* RESTRICT triangleVertices, GLOBAL const int* RESTRICT edgeNeighbor,
                          GLOBAL const int* RESTRICT fanStart, GLOBAL const int* RESTRICT fan,
                          GLOBAL const mixed4* RESTRICT meshFrame, GLOBAL const mixed4* RESTRICT meshOmega,
                          GLOBAL const int* RESTRICT candidates, GLOBAL const int* RESTRICT candidateCount,
                          GLOBAL const mixed4* RESTRICT oldA, GLOBAL const mixed4* RESTRICT oldB, GLOBAL const int* RESTRICT wallCount,
                          GLOBAL mixed4* RESTRICT newA, GLOBAL mixed4* RESTRICT newB, GLOBAL int* RESTRICT wallCountTrial,
                          GLOBAL mm_long* RESTRICT force, GLOBAL mm_long* RESTRICT torque, GLOBAL mm_long* RESTRICT meshLoad,
                          GLOBAL mixed* RESTRICT rowEnergy, GLOBAL mixed* RESTRICT rowDissipation, GLOBAL int* RESTRICT rowWall,
                          GLOBAL mixed* RESTRICT rowMaxOverlap, GLOBAL int* RESTRICT status,
                          mixed historyDt, mixed guardDt, mixed forceScale, mixed torqueScale, mixed meshForceScale,
                          mixed meshTorqueScale, int history, int hasSpins, int hasDampingSpins, int atContactPoint,
                          int wet, GLOBAL const mixed* RESTRICT bridgeReach, GLOBAL mixed* RESTRICT rowBridgeWork,
                          GLOBAL int* RESTRICT rowBridges, GLOBAL mixed* RESTRICT lawFault) {
    if (status[DEM_S_HALTED] != 0)
        return;
    for (int i = GLOBAL_ID; i < NUM_PARTICLES; i += GLOBAL_SIZE) {
        wallCountTrial[i] = 0;
        const int numCandidates = candidateCount[i];
        if (numCandidates == 0) {
            rowWall[4 * i] = rowWall[4 * i + 1] = rowWall[4 * i + 2] = 0;
            continue;
        }
        const mixed3 x = demLoadPosition(posq, posqCorrection, i);
        const mixed ri = radius[i];
        DemWallCandidate found[MAX_FOUND];
        int dropped = 0;
        const mixed reach = wet ? ri + bridgeReach[material[i]] : ri;
        const int n = demFindWallContacts(i, x, ri, reach, el, candidates, numCandidates, triangleMesh, triangleVertices, edgeNeighbor,
                                          fanStart, fan, found, &dropped, status);
        int used[MAX_WALL_CONTACTS];
        for (int k = 0; k < MAX_WALL_CONTACTS; k++)
            used[k] = 0;
        const int committed = history ? wallCount[i] : 0;
        int trial = 0;
        mixed3 fi = make_mixed3(0, 0, 0), ti = make_mixed3(0, 0, 0);
        mixed energy = 0, normalDamping = 0, tangentialDamping = 0, sliding = 0, rolling = 0, maxOverlap = 0;
        mixed capillary = 0, bridgeViscous = 0;
        int face = 0, edge = 0, vertex = 0, bridges = 0;
        for (int c = 0; c < n; c++) {
            const int t = found[c].triangle, m = triangleMesh[t];
            const mixed dist = sqrt(found[c].distance2);
            DemContactInput s;
            s.normal = dist > 0 ? demScale(demSub(x, found[c].point), 1 / dist) : demElementVector(el, t, DEM_E_NORMAL);
            s.overlap = ri - dist;
            s.armI = dist;
            s.armJ = 0;
            s.effectiveMass = mass[i];
            s.effectiveRadius = ri;
            s.circleDistance = dist;
            s.radiusI = ri;
            s.radiusJ = -1;
            s.rollingInverseInertia = invInertia[i];
            const mixed3 nrm = s.normal;
            const mixed4 om4 = meshOmega[m];
            const mixed3 omega = make_mixed3(om4.x, om4.y, om4.z);
            mixed3 wallVelocity = make_mixed3(0, 0, 0);
            if (om4.w != 0) {   /* a rotating mesh */
                const mixed4 o4 = meshFrame[2 * m];
                const mixed3 at = atContactPoint ? found[c].point : demElementVector(el, t, DEM_E_REFERENCE);
                wallVelocity = demCross(omega, demSub(at, make_mixed3(o4.x, o4.y, o4.z)));
            }
            const mixed4 vh = vHistory[i], vd = vDamping[i];
            s.historyVelocity = demSub(make_mixed3(vh.x, vh.y, vh.z), wallVelocity);
            s.dampingVelocity = demSub(make_mixed3(vd.x, vd.y, vd.z), wallVelocity);
            s.relativeSpin = make_mixed3(0, 0, 0);
            if (hasSpins)
                s.historyVelocity = demAdd(s.historyVelocity, demCross(demSpinAt(wHistory, i), demScale(nrm, -s.armI)));
            if (hasDampingSpins) {
                const mixed3 wd = demSpinAt(wDamping, i);
                s.dampingVelocity = demAdd(s.dampingVelocity, demCross(wd, demScale(nrm, -s.armI)));
                s.relativeSpin = demSub(wd, omega);
            }
            const DemContactParameters p = demLaw(wallLaws, m * NUM_MATERIALS + material[i]);
            /* History: the same element, else the committed contact of this mesh whose normal is closest. */
            mixed3 xi = make_mixed3(0, 0, 0);
            int match = -1, matchBridged = 0;
            if (history) {
                mixed best = 0.8;
                for (int k = 0; k < committed; k++) {
                    const mixed4 a = oldA[i * MAX_WALL_CONTACTS + k], b = oldB[i * MAX_WALL_CONTACTS + k];
                    if (!used[k] && (int) a.w == m) {
                        const mixed score = demSlotTriangle(b) == t ? 2.0 : demDot(make_mixed3(a.x, a.y, a.z), nrm);
                        if (score > best) {
                            best = score;
                            match = k;
                        }
                    }
                }
                if (match >= 0) {
                    used[match] = 1;
                    const mixed4 b = oldB[i * MAX_WALL_CONTACTS + match];
                    xi = make_mixed3(b.x, b.y, b.z);
                    matchBridged = demSlotBridged(b);
                }
            }
            const int touching = !wet || found[c].distance2 < ri * ri;
            const int bridged = wet && p.cohesionLaw != DEM_COHESION_NONE &&
                                (touching || (matchBridged && -s.overlap <= p.ruptureDistance));
            if (!touching && !bridged) {
                if (match >= 0)
                    used[match] = 0;
                continue;
            }
            if (!touching)
                xi = make_mixed3(0, 0, 0);   /* the spring ends with the contact */
            DemContactOutput r = touching ? demContact(&p, &s, &xi, historyDt, guardDt, status, lawFault) : demNoContact();
            if (bridged) {
                const DemBridgeOutput b = demEvaluateBridge(&p, &s, historyDt);
                r.forceOnI = demAdd(r.forceOnI, demScale(nrm, b.normalForce));
                capillary += b.capillaryWork;
                bridgeViscous += b.viscousWork;
                bridges++;
            }
            if (history && trial < MAX_WALL_CONTACTS) {
                newA[i * MAX_WALL_CONTACTS + trial] = make_mixed4(nrm.x, nrm.y, nrm.z, (mixed) m);
                newB[i * MAX_WALL_CONTACTS + trial] = make_mixed4(xi.x, xi.y, xi.z, bridged ? (mixed) (-t - 1) : (mixed) t);
                trial++;
            }
            fi = demAdd(fi, r.forceOnI);
            ti = demAdd(ti, r.torqueOnI);
            const mixed4 o4 = meshFrame[2 * m];
            const mixed3 loadOrigin = om4.w != 0 ? make_mixed3(o4.x, o4.y, o4.z) : make_mixed3(0, 0, 0);
            const mixed3 meshTorque = demAdd(demCross(demSub(found[c].point, loadOrigin), demNeg(r.forceOnI)), r.torqueOnJ);
            demAddFixed3(meshLoad, 2 * m, demNeg(r.forceOnI), meshForceScale, status);
            demAddFixed3(meshLoad, 2 * m + 1, meshTorque, meshTorqueScale, status);
            energy += r.energy;
            normalDamping += r.normalDamping;
            tangentialDamping += r.tangentialDamping;
            sliding += r.sliding;
            rolling += r.rolling;
            if (!touching)
                continue;   /* a bridge across a gap: no contact to count */
            const int feature = found[c].feature;
            face += feature == DEM_FACE;
            edge += feature >= DEM_EDGE0 && feature < DEM_VERTEX0;
            vertex += feature >= DEM_VERTEX0;
            maxOverlap = fmax(maxOverlap, s.overlap);
        }
        if (history)
            wallCountTrial[i] = trial;
        if (n > 0) {
            demAddFixed3(force, i, fi, forceScale, status);
            demAddFixed3(torque, i, ti, torqueScale, status);
        }
        rowEnergy[i] += energy;
        rowMaxOverlap[i] = fmax(rowMaxOverlap[i], maxOverlap);
        rowWall[4 * i] = face;
        rowWall[4 * i + 1] = edge;
        rowWall[4 * i + 2] = vertex;
        if (historyDt > 0) {
            rowDissipation[4 * i] += normalDamping;
            rowDissipation[4 * i + 1] += tangentialDamping;
            rowDissipation[4 * i + 2] += sliding;
            rowDissipation[4 * i + 3] += rolling;
            rowWall[4 * i + 3] += dropped;
        }
        if (wet) {
            rowBridges[i] += bridges;
            if (historyDt > 0) {
                rowBridgeWork[2 * i] += capillary;
                rowBridgeWork[2 * i + 1] += bridgeViscous;
            }
        }
    }
}
