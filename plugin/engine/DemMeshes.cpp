// The engine's meshes: their topology (edge neighbours and vertex fans, for telling a real edge or
// vertex contact from a seam), and their motion (angles counted in steps, elements turned from the
// reference so that nothing drifts).
#include "DemEngine.h"
#include "openmm/OpenMMException.h"
#include <algorithm>
#include <cmath>
#include <string>
#include <utility>

using namespace OpenMMDem;
using namespace OpenMM;
using namespace OpenMMDem::ContactLaws;
using namespace OpenMMDem::TriangleGeometry;

void DemEngine::initializeMeshes(const DemForce& force) {
    meshes.clear();
    for (int m = 0; m < force.getNumMeshes(); m++) {
        Mesh mesh;
        force.getMeshParameters(m, mesh.reference, mesh.triangles, mesh.material, mesh.stiffness);
        if (mesh.stiffness <= 0.0)
            mesh.stiffness = force.getStiffness();
        mesh.rotating = force.getMeshIsRotating(m);
        double rpm;
        force.getMeshRotation(m, mesh.origin, mesh.axis, rpm);
        mesh.rpmParameter = DemForce::getMeshRpmParameterName(m);
        mesh.maxAxisDistance = 0.0;
        for (const Vec3& v : mesh.reference) {
            Vec3 r = v - mesh.origin;
            Vec3 radial = r - mesh.axis * r.dot(mesh.axis);
            mesh.maxAxisDistance = std::max(mesh.maxAxisDistance, std::sqrt(radial.dot(radial)));
        }
        int numTriangles = (int) mesh.triangles.size() / 3;
        // Edge neighbours: an edge shared by exactly two triangles links them.
        std::map<std::pair<int, int>, std::vector<std::pair<int, int>>> edges;
        for (int t = 0; t < numTriangles; t++)
            for (int k = 0; k < 3; k++) {
                int a = mesh.triangles[3 * t + k], b = mesh.triangles[3 * t + (k + 1) % 3];
                edges[{std::min(a, b), std::max(a, b)}].push_back({t, k});
            }
        mesh.edgeNeighbor.assign(3 * numTriangles, -1);
        for (auto& e : edges)
            if (e.second.size() == 2) {
                mesh.edgeNeighbor[3 * e.second[0].first + e.second[0].second] = e.second[1].first;
                mesh.edgeNeighbor[3 * e.second[1].first + e.second[1].second] = e.second[0].first;
            }
        int numVertices = (int) mesh.reference.size();
        mesh.fanStart.assign(numVertices + 1, 0);
        for (int v : mesh.triangles)
            mesh.fanStart[v + 1]++;
        for (int v = 0; v < numVertices; v++)
            mesh.fanStart[v + 1] += mesh.fanStart[v];
        mesh.fan.resize(mesh.triangles.size());
        std::vector<int> fill(mesh.fanStart.begin(), mesh.fanStart.end() - 1);
        for (int t = 0; t < numTriangles; t++)
            for (int k = 0; k < 3; k++)
                mesh.fan[fill[mesh.triangles[3 * t + k]]++] = t;
        meshes.push_back(mesh);
        updateMeshElements(meshes.back(), 0.0);
    }
}

double DemEngine::meshAngle(const Mesh& mesh) const {
    return mesh.angleBase + (double) mesh.stepsSinceBase * mesh.omegaBase * mesh.dtBase;
}

double DemEngine::getMeshAngle(int m) const {
    if (m < 0 || m >= (int) meshes.size())
        throw OpenMMException("DemIntegrator: mesh index out of range: " + std::to_string(m));
    return meshAngle(meshes[m]);
}

void DemEngine::setMeshAngle(int m, double angle) {
    if (m < 0 || m >= (int) meshes.size())
        throw OpenMMException("DemIntegrator: mesh index out of range: " + std::to_string(m));
    if (!meshes[m].rotating && angle != 0.0)
        throw OpenMMException("DemIntegrator: mesh " + std::to_string(m) + " does not rotate; its angle is always 0");
    meshes[m].angleBase = angle;
    meshes[m].stepsSinceBase = 0;
}

Vec3 DemEngine::meshAngularVelocity(const Mesh& mesh, const std::map<std::string, double>& parameters) const {
    if (!mesh.rotating)
        return Vec3();
    double rpm = parameters.at(mesh.rpmParameter);
    // rad/ps; the package's positive sense is a left-handed turn about the axis.
    return mesh.axis * (-2.0 * M_PI * rpm / 60.0 * 1e-12);
}

void DemEngine::advanceMeshAngles(const std::map<std::string, double>& parameters, double dt) {
    for (Mesh& mesh : meshes) {
        if (!mesh.rotating)
            continue;
        double omega = 2.0 * M_PI * parameters.at(mesh.rpmParameter) / 60.0 * 1e-12;
        if (omega != mesh.omegaBase || dt != mesh.dtBase) {
            mesh.angleBase = meshAngle(mesh);
            mesh.stepsSinceBase = 0;
            mesh.omegaBase = omega;
            mesh.dtBase = dt;
        }
        mesh.stepsSinceBase++;
    }
}

void DemEngine::updateMeshElements(Mesh& mesh, double angle) {
    if (prepareMeshElements(mesh, angle)) {
        rotateMeshElements(mesh, angle, nullptr, 0, (int) mesh.elements.size());
        mesh.elementsAngle = angle;
        mesh.elementsValid = true;
    }
    mesh.reachableAngle = angle;
    mesh.reachableValid = true;
}

bool DemEngine::prepareReachableElements(Mesh& mesh, double angle) {
    if (mesh.reachableValid && angle == mesh.reachableAngle)
        return false;
    if (!prepareMeshElements(mesh, angle)) {
        mesh.reachableAngle = angle;   // all of them are at the angle already
        mesh.reachableValid = true;
        return false;
    }
    // once the reachable elements are turned, the others are left behind at the last angle
    mesh.elementsValid = false;
    return true;
}

bool DemEngine::prepareMeshElements(Mesh& mesh, double angle) {
    if (mesh.elementsValid && angle == mesh.elementsAngle)
        return false;
    int numTriangles = (int) mesh.triangles.size() / 3;
    if (mesh.referenceElements.empty()) {
        mesh.referenceElements.resize(numTriangles);
        for (int t = 0; t < numTriangles; t++)
            mesh.referenceElements[t] = makeElement(mesh.reference[mesh.triangles[3 * t]], mesh.reference[mesh.triangles[3 * t + 1]],
                                                    mesh.reference[mesh.triangles[3 * t + 2]]);
    }
    if (!mesh.rotating || angle == 0.0) {
        mesh.elements = mesh.referenceElements;
        mesh.elementsAngle = angle;
        mesh.elementsValid = true;
        return false;
    }
    mesh.elements.resize(numTriangles);
    return true;
}

void DemEngine::rotateMeshElements(Mesh& mesh, double angle, const int* which, int begin, int end) const {
    // Rotate the element vectors of angle 0 about the axis (the package's sense: +x towards +z for +y):
    // the same elements as building them from rotated nodes up to round-off, without a square root or a
    // division, and always from the reference, so nothing drifts.
    const Vec3 o = mesh.origin, a = mesh.axis;
    const double c = std::cos(angle), s = -std::sin(angle);
    auto direction = [&](const Vec3& d) { return d * c + a.cross(d) * s + a * (a.dot(d) * (1.0 - c)); };
    for (int j = begin; j < end; j++) {
        const int t = which != nullptr ? which[j] : j;
        const Element& r = mesh.referenceElements[t];
        Element& e = mesh.elements[t];
        for (int k = 0; k < 3; k++) {
            e.node[k] = o + direction(r.node[k] - o);
            e.side[k] = direction(r.side[k]);
            e.edgeNormal[k] = direction(r.edgeNormal[k]);
        }
        e.normal = direction(r.normal);
        e.reference = o + direction(r.reference - o);
    }
}

void DemEngine::setReachableElements() {
    // What findWallContacts and remakeNearWall read: a particle's candidates, and for its seam rules the
    // triangle across each edge of a candidate and the triangles around each of its vertices.
    std::vector<std::vector<char>> marked(meshes.size());
    for (size_t m = 0; m < meshes.size(); m++)
        if (meshes[m].rotating)
            marked[m].assign(meshes[m].triangles.size() / 3, 0);
    const bool built = wallStart.size() == (size_t) numParticles + 1;
    const size_t candidates = built ? wallCandidates.size() / 2 : 0;
    for (size_t c = 0; c < candidates; c++) {
        const int m = wallCandidates[2 * c], t = wallCandidates[2 * c + 1];
        if (!meshes[m].rotating)
            continue;
        const Mesh& mesh = meshes[m];
        std::vector<char>& mark = marked[m];
        mark[t] = 1;
        for (int k = 0; k < 3; k++) {
            const int across = mesh.edgeNeighbor[3 * t + k], vertex = mesh.triangles[3 * t + k];
            if (across >= 0)
                mark[across] = 1;
            for (int f = mesh.fanStart[vertex]; f < mesh.fanStart[vertex + 1]; f++)
                mark[mesh.fan[f]] = 1;
        }
    }
    for (size_t m = 0; m < meshes.size(); m++) {
        Mesh& mesh = meshes[m];
        mesh.reachable.clear();
        for (size_t t = 0; t < marked[m].size(); t++)
            if (marked[m][t])
                mesh.reachable.push_back((int) t);
        mesh.reachableValid = false;   // a new set: turned at the next evaluation
    }
}
