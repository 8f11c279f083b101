#ifndef OPENMMDEM_CONTACTLAWS_H_
#define OPENMMDEM_CONTACTLAWS_H_

/*
 * The contact laws of DemForce for the C++ engine.  The laws themselves are written once, in
 * laws/ContactLawSource.h, as plain functions over a small vector type; this header gives them the
 * C++ meanings of its macros (double, OpenMM::Vec3) and includes them in this namespace.  The GPU
 * kernels paste the same file into their source.  All quantities in OpenMM units (nm, ps, Da, kJ/mol).
 */

#include "openmm/Vec3.h"
#include <algorithm>
#include <cmath>

namespace OpenMMDem {
namespace ContactLaws {

using OpenMM::Vec3;

class NormalLawProgram;

#define DEM_REAL double
#define DEM_REAL3 OpenMM::Vec3
#define DEM_MAKE3(x, y, z) OpenMM::Vec3(x, y, z)
#define DEM_FN inline
#define DEM_SQRT(x) std::sqrt(x)
#define DEM_FMAX(a, b) std::max<double>(a, b)
#define DEM_FMIN(a, b) std::min<double>(a, b)
#define DEM_X(v) (v)[0]
#define DEM_Y(v) (v)[1]
#define DEM_Z(v) (v)[2]
/* the user's normal law (DEM_NORMAL_CUSTOM) on the CPU: a compiled Lepton expression, one per thread */
#define DEM_PARAMETERS_EXTRA const NormalLawProgram* customLaw;
#include "laws/ContactLawSource.h"
#undef DEM_REAL
#undef DEM_REAL3
#undef DEM_MAKE3
#undef DEM_FN
#undef DEM_SQRT
#undef DEM_FMAX
#undef DEM_FMIN
#undef DEM_X
#undef DEM_Y
#undef DEM_Z
#undef DEM_PARAMETERS_EXTRA

/** Damping ratio zeta of a linear spring-dashpot whose restitution is e (Eq. 12: eta = 2 zeta sqrt(m k)). */
inline double dampingRatio(double restitution) {
    if (restitution >= 1.0)
        return 0.0;
    double lne = std::log(restitution);
    return -lne / std::sqrt(M_PI * M_PI + lne * lne);
}

/** Run-constant parameters of one contact (a pair of materials and the spring constants). */
struct ContactParameters {
    double stiffness;            // k
    double tangentialStiffness;  // k_t
    double tangentialDampingRatio;  // eta_t / eta_n
    double friction;             // mu
    double rollingArm;           // lever of the rolling-friction torque (already scaled), 0 = none
    bool includeNormalSpring;    // false when a CustomNonbondedForce carries k*delta
};

/** Geometry and kinematics of one contact, seen from body i; body j is a sphere or a wall. */
struct ContactState {
    Vec3 normal;        // unit vector from j towards i
    double overlap;     // delta > 0
    double armI, armJ;  // distances from the centres to the contact point (armJ unused for walls)
    double eta;         // normal dashpot coefficient 2 zeta sqrt(m* k) (Eq. 12), m* the effective mass
    Vec3 historyVelocity;  // relative velocity of the contact point (i minus j), half-step values
    Vec3 dampingVelocity;  // the same with the velocities the dashpots are fed
    Vec3 relativeSpin;     // omega_i - omega_j (dashpot-fed values), for rolling friction
    double rollingInverseInertia;  // 1/I_i + 1/I_j (1/I_i for a wall)
};

struct ContactResult {
    Vec3 forceOnI;
    Vec3 torqueOnI, torqueOnJ;
    double normalForce;  // signed magnitude along the normal, spring included even if not applied
    double energy;       // elastic normal energy of the part this force applies
};

/**
 * Evaluate one contact.  xi is the tangential spring of the contact (in: last committed value, out:
 * the value after this step); historyDt is the time over which it advances (0 to evaluate at the
 * committed state, as when OpenMM asks for forces outside a step); guardDt is the step used to keep
 * rolling friction from reversing the spin.
 */
inline ContactResult evaluateContact(const ContactParameters& p, const ContactState& s, Vec3& xi,
                                     double historyDt, double guardDt) {
    ContactResult r;
    const Vec3& n = s.normal;
    const double eta = s.eta;
    double vn = s.dampingVelocity.dot(n);
    double spring = p.stiffness * s.overlap;
    double damping = -eta * vn;
    r.normalForce = spring + damping;
    double applied = (p.includeNormalSpring ? spring : 0.0) + damping;
    r.energy = p.includeNormalSpring ? 0.5 * spring * s.overlap : 0.0;
    // Coulomb and rolling limits use the compressive part only: a tensile dashpot tail must not
    // keep friction acting as the spheres separate.
    double compressive = std::max(r.normalForce, 0.0);
    Vec3 force = n * applied;
    Vec3 torqueI, torqueJ;
    if (p.friction > 0.0) {
        // Rotate the stored spring into the current tangent plane, keeping its length.
        double len2 = xi.dot(xi);
        if (len2 > 0.0) {
            Vec3 t = xi - n * xi.dot(n);
            double tlen2 = t.dot(t);
            xi = (tlen2 > 0.0 ? t * std::sqrt(len2 / tlen2) : Vec3());
        }
        Vec3 vtHistory = s.historyVelocity - n * s.historyVelocity.dot(n);
        Vec3 vtDamping = s.dampingVelocity - n * vn;
        xi += vtHistory * historyDt;
        double etaT = p.tangentialDampingRatio * eta;
        Vec3 ft = xi * (-p.tangentialStiffness) - vtDamping * etaT;
        double ftLen = std::sqrt(ft.dot(ft));
        double cap = p.friction * compressive;
        if (ftLen > cap) {
            ft = (ftLen > 0.0 ? ft * (cap / ftLen) : Vec3());
            xi = (ft + vtDamping * etaT) * (-1.0 / p.tangentialStiffness);
        }
        force += ft;
        // The contact point lies at -armI*n from i and +armJ*n from j.
        torqueI = (n * (-s.armI)).cross(ft);
        torqueJ = (n * s.armJ).cross(-ft);
    }
    if (p.rollingArm > 0.0 && compressive > 0.0) {
        Vec3 w = s.relativeSpin - n * s.relativeSpin.dot(n);
        double wLen = std::sqrt(w.dot(w));
        if (wLen > 0.0) {
            double magnitude = compressive * p.rollingArm;
            // Never reverse the relative rolling within one step.
            if (guardDt > 0.0)
                magnitude = std::min(magnitude, wLen / (guardDt * s.rollingInverseInertia));
            Vec3 m = w * (-magnitude / wLen);
            torqueI += m;
            torqueJ -= m;
        }
    }
    r.forceOnI = force;
    r.torqueOnI = torqueI;
    r.torqueOnJ = torqueJ;
    return r;
}

/** Distance from centre i to the plane of the contact circle of two overlapping spheres. */
inline double contactPlaneDistance(double d, double ri, double rj) {
    return (d * d + ri * ri - rj * rj) / (2.0 * d);
}

/** Radius of the contact circle of two overlapping spheres at centre distance d. */
inline double contactCircleRadius(double d, double ri, double rj) {
    double x = contactPlaneDistance(d, ri, rj);
    return std::sqrt(std::max(ri * ri - x * x, 0.0));
}

} // namespace ContactLaws
} // namespace OpenMMDem

#endif
