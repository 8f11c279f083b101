#ifndef OPENMMDEM_TRIANGLEGEOMETRY_H_
#define OPENMMDEM_TRIANGLEGEOMETRY_H_

/*
 * Element geometry of the finite wall method (Kremmer & Favier 2001a, as Watson et al. section 3.2
 * describe it): reference point c_r (incentre), unit normal u_c, side vectors o^k and in-plane edge
 * normals og^k; a planar penetration test, then face / edge / vertex classification.
 */

#include "openmm/Vec3.h"
#include <cmath>

namespace OpenMMDem {
namespace TriangleGeometry {

using OpenMM::Vec3;

/** Which feature of a triangle is closest to a point. */
enum Feature { Face = 0, Edge0 = 1, Edge1 = 2, Edge2 = 3, Vertex0 = 4, Vertex1 = 5, Vertex2 = 6 };

inline bool isEdge(int f) { return f >= Edge0 && f <= Edge2; }
inline bool isVertex(int f) { return f >= Vertex0; }

/** Element vectors of one triangle; edge k runs from vertex k to vertex (k+1)%3. */
struct Element {
    // The planar penetration test, which rejects most candidates, reads only the first two: keep them
    // in one cache line.
    Vec3 normal;         // u_c
    Vec3 reference;      // c_r, the incentre
    Vec3 node[3];
    Vec3 side[3];        // o^k = node[k+1] - node[k]
    Vec3 edgeNormal[3];  // og^k: unit, in the plane, pointing out of the element across side k
};

inline Element makeElement(const Vec3& a, const Vec3& b, const Vec3& c) {
    Element e;
    e.node[0] = a; e.node[1] = b; e.node[2] = c;
    for (int k = 0; k < 3; k++)
        e.side[k] = e.node[(k + 1) % 3] - e.node[k];
    Vec3 n = e.side[0].cross(e.node[2] - e.node[0]);
    e.normal = n / std::sqrt(n.dot(n));
    double len[3];
    for (int k = 0; k < 3; k++) {
        Vec3 og = e.side[k].cross(e.normal);
        e.edgeNormal[k] = og / std::sqrt(og.dot(og));
        len[k] = std::sqrt(e.side[k].dot(e.side[k]));
    }
    // Incentre: vertices weighted by the lengths of the opposite sides.
    double wa = len[1], wb = len[2], wc = len[0];
    e.reference = (a * wa + b * wb + c * wc) / (wa + wb + wc);
    return e;
}

/** Signed distance of point p from the element's plane (positive on the side u_c points to). */
inline double planeDistance(const Element& e, const Vec3& p) {
    return (p - e.reference).dot(e.normal);
}

/**
 * Closest point of the triangle to p and the feature it lies on (Voronoi regions of the vertices,
 * edges and face).  The face test uses the in-plane edge normals og^k; the rest follows the usual
 * barycentric region tests.
 */
inline Vec3 closestPoint(const Element& e, const Vec3& p, int& feature) {
    const Vec3 &a = e.node[0], &b = e.node[1], &c = e.node[2];
    // Fast path: the projection lies inside the element.
    if ((p - a).dot(e.edgeNormal[0]) <= 0.0 && (p - b).dot(e.edgeNormal[1]) <= 0.0 &&
        (p - c).dot(e.edgeNormal[2]) <= 0.0) {
        feature = Face;
        return p - e.normal * planeDistance(e, p);
    }
    Vec3 ab = b - a, ac = c - a, ap = p - a;
    double d1 = ab.dot(ap), d2 = ac.dot(ap);
    if (d1 <= 0.0 && d2 <= 0.0) { feature = Vertex0; return a; }
    Vec3 bp = p - b;
    double d3 = ab.dot(bp), d4 = ac.dot(bp);
    if (d3 >= 0.0 && d4 <= d3) { feature = Vertex1; return b; }
    double vc = d1 * d4 - d3 * d2;
    if (vc <= 0.0 && d1 >= 0.0 && d3 <= 0.0) {
        feature = Edge0;
        return a + ab * (d1 / (d1 - d3));
    }
    Vec3 cp = p - c;
    double d5 = ab.dot(cp), d6 = ac.dot(cp);
    if (d6 >= 0.0 && d5 <= d6) { feature = Vertex2; return c; }
    double vb = d5 * d2 - d1 * d6;
    if (vb <= 0.0 && d2 >= 0.0 && d6 <= 0.0) {
        feature = Edge2;
        return a + ac * (d2 / (d2 - d6));
    }
    double va = d3 * d6 - d5 * d4;
    if (va <= 0.0 && (d4 - d3) >= 0.0 && (d5 - d6) >= 0.0) {
        feature = Edge1;
        return b + (c - b) * ((d4 - d3) / ((d4 - d3) + (d5 - d6)));
    }
    // Inside by the barycentric test although the og test said outside (round-off at an edge).
    feature = Face;
    double denom = 1.0 / (va + vb + vc);
    return a + ab * (vb * denom) + ac * (vc * denom);
}

inline double closestDistanceSquared(const Element& e, const Vec3& p) {
    int f;
    Vec3 q = closestPoint(e, p, f);
    Vec3 d = p - q;
    return d.dot(d);
}

} // namespace TriangleGeometry
} // namespace OpenMMDem

#endif
