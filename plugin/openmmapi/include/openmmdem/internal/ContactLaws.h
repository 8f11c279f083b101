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
// Inlined into the pair and wall loops: called once per contact, a call would pass the input and
// output structs through memory.
#define DEM_FN inline __attribute__((always_inline))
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

/** Lian et al.'s rupture distance of a liquid bridge of volume V and contact angle theta: (1 + theta/2) V^(1/3). */
inline double bridgeRuptureDistance(double volume, double contactAngle) {
    return (1.0 + 0.5 * contactAngle) * std::cbrt(volume);
}

/** The squeeze-film force of a bridge's liquid uses a gap of at least this times R* (its 1/S would diverge at contact). */
constexpr double BridgeMinimumSeparationRatio = 0.01;

/** Distance from centre i to the plane of the contact circle of two overlapping spheres. */
inline double contactPlaneDistance(double d, double ri, double rj) {
    return (d * d + ri * ri - rj * rj) / (2.0 * d);
}

} // namespace ContactLaws
} // namespace OpenMMDem

#endif
