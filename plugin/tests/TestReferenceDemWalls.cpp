// Sphere-triangle contacts of the finite wall method: face, edge and vertex, and one contact on a seam.
#include "DemTestSupport.h"
#include "openmmdem/DemForce.h"
#include "openmmdem/DemIntegrator.h"
#include "openmmdem/internal/TriangleGeometry.h"
#include "OpenMM.h"
#include <vector>

using namespace OpenMM;
using namespace OpenMMDem;

static Vec3 wallForce(const std::vector<Vec3>& vertices, const std::vector<int>& triangles, const Vec3& centre,
                      double r, int& contacts) {
    System system;
    system.addParticle(1.0);
    DemForce* force = new DemForce(1000.0);
    int m = force->addMaterial(1.0, 0.0, 0.0);
    force->addParticle(r, m);
    force->addMesh(vertices, triangles, m);
    system.addForce(force);
    DemIntegrator integrator(1e-3);
    Context context(system, integrator, Platform::getPlatformByName("Reference"));
    context.setPositions({centre});
    Vec3 f = context.getState(State::Forces).getForces()[0];
    DemContactStatistics s = force->getContactStatistics(context);
    contacts = s.wallFaceContacts + s.wallEdgeContacts + s.wallVertexContacts;
    return f;
}

static void testClosestFeature() {
    using namespace TriangleGeometry;
    Element e = makeElement(Vec3(0, 0, 0), Vec3(1, 0, 0), Vec3(0, 1, 0));
    int f;
    Vec3 q = closestPoint(e, Vec3(0.2, 0.2, 0.5), f);
    DEM_ASSERT(f == Face);
    DEM_ASSERT_NEAR(0.2, q[0], 1e-15);
    q = closestPoint(e, Vec3(0.5, -0.3, 0.1), f);
    DEM_ASSERT(f == Edge0);
    DEM_ASSERT_NEAR(0.5, q[0], 1e-15);
    DEM_ASSERT_NEAR(0.0, q[1], 1e-15);
    q = closestPoint(e, Vec3(-0.5, -0.5, 0.0), f);
    DEM_ASSERT(f == Vertex0);
    // the incentre of a 3-4-5 triangle lies at (1, 1) from the right angle
    Element t = makeElement(Vec3(0, 0, 0), Vec3(4, 0, 0), Vec3(0, 3, 0));
    DEM_ASSERT_NEAR(1.0, t.reference[0], 1e-14);
    DEM_ASSERT_NEAR(1.0, t.reference[1], 1e-14);
}

static void testFaceEdgeVertexForces() {
    std::vector<Vec3> v = {Vec3(0, 0, 0), Vec3(10, 0, 0), Vec3(0, 0, 10)};
    std::vector<int> t = {0, 2, 1};  // normal +y
    const double r = 1.0, k = 1000.0;
    int n;
    Vec3 f = wallForce(v, t, Vec3(2, 0.9, 2), r, n);
    DEM_ASSERT(n == 1);
    DEM_ASSERT_NEAR(k * 0.1, f[1], 1e-12);
    DEM_ASSERT_NEAR(0.0, f[0], 1e-12);
    // beyond edge z = 0: the force points from the closest edge point (3, 0, 0) to the centre
    Vec3 c(3, 0.6, -0.6);
    f = wallForce(v, t, c, r, n);
    double dist = std::sqrt(0.72);
    Vec3 dir = (c - Vec3(3, 0, 0)) / dist;
    for (int k3 = 0; k3 < 3; k3++)
        DEM_ASSERT_NEAR(k * (r - dist) * dir[k3], f[k3], 1e-12);
    // beyond the vertex at the origin
    c = Vec3(-0.5, 0.5, -0.5);
    f = wallForce(v, t, c, r, n);
    dist = std::sqrt(0.75);
    for (int k3 = 0; k3 < 3; k3++)
        DEM_ASSERT_NEAR(k * (r - dist) * c[k3] / dist, f[k3], 1e-12);
}

static void testMeshLoads() {
    // The mesh feels minus the force on the sphere, applied at the contact point (here the edge point
    // (3, 0, 0)); the torque is about the mesh's rotation origin.  Only steps count towards the sums.
    System system;
    system.addParticle(1.0);
    DemForce* force = new DemForce(1000.0);
    int m = force->addMaterial(1.0, 0.0, 0.0);
    force->addParticle(1.0, m);
    force->addMesh({Vec3(0, 0, 0), Vec3(10, 0, 0), Vec3(0, 0, 10)}, {0, 2, 1}, m);
    const Vec3 origin(1, 0, 2);
    force->setMeshRotation(0, origin, Vec3(0, 1, 0), 0.0);
    system.addForce(force);
    DemIntegrator integrator(1e-3);
    Context context(system, integrator, Platform::getPlatformByName("Reference"));
    context.setPositions({Vec3(3, 0.6, -0.6)});
    Vec3 f = context.getState(State::Forces).getForces()[0];
    std::vector<Vec3> forces, torques;
    force->getMeshLoads(context, forces, torques);
    DEM_ASSERT(forces.size() == 1 && torques.size() == 1);
    Vec3 expected = (Vec3(3, 0, 0) - origin).cross(-f);
    for (int d = 0; d < 3; d++) {
        DEM_ASSERT_NEAR(-f[d], forces[0][d], 1e-14);
        DEM_ASSERT_NEAR(expected[d], torques[0][d], 1e-13);
    }
    DEM_ASSERT(force->getMeshLoadSums(context, forces, torques) == 0);
    integrator.step(3);
    DEM_ASSERT(force->getMeshLoadSums(context, forces, torques) == 3);
    DEM_ASSERT(forces[0].dot(forces[0]) > 0.0);
    force->resetMeshLoadSums(context);
    DEM_ASSERT(force->getMeshLoadSums(context, forces, torques) == 0);
}

static void testSeamOfCoplanarTriangles() {
    // Two triangles sharing the diagonal of a square: a sphere anywhere across the seam feels exactly
    // what it feels on one large triangle.
    std::vector<Vec3> square = {Vec3(-5, 0, -5), Vec3(5, 0, -5), Vec3(5, 0, 5), Vec3(-5, 0, 5)};
    std::vector<int> two = {0, 2, 1, 0, 3, 2};
    std::vector<Vec3> big = {Vec3(-50, 0, -50), Vec3(50, 0, -50), Vec3(0, 0, 50)};
    std::vector<int> one = {0, 2, 1};
    for (double s = -0.3; s <= 0.3001; s += 0.05) {
        Vec3 c(1.0 + s, 0.95, 1.0 - s);  // the seam is the line x = z
        int n1, n2;
        Vec3 f1 = wallForce(square, two, c, 1.0, n2);
        Vec3 f2 = wallForce(big, one, c, 1.0, n1);
        DEM_ASSERT(n1 == 1 && n2 == 1);
        for (int k3 = 0; k3 < 3; k3++)
            DEM_ASSERT_NEAR(f2[k3], f1[k3], 1e-12);
    }
}

int main() {
    return runTests("TestReferenceDemWalls", [] {
        testClosestFeature();
        testFaceEdgeVertexForces();
        testMeshLoads();
        testSeamOfCoplanarTriangles();
    });
}
