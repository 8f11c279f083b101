#ifndef OPENMMDEM_CONTACTEVALUATION_H_
#define OPENMMDEM_CONTACTEVALUATION_H_

// One contact evaluated by the scene's laws: the pair and wall loops call this (whole, or in its parts)
// and nothing else of the contact model, so that adding a law never touches them.
#include "openmmdem/internal/NormalLawProgram.h"
#include "openmmdem/internal/ContactLaws.h"

namespace OpenMMDem {
namespace ContactLaws {

/** The inputs of a user's normal law at this contact, in NormalLawProgram's order. */
inline void normalLawVariables(const DemContactParameters& p, const DemContactInput& in, double* v) {
    v[NormalLawProgram::Delta] = in.overlap;
    v[NormalLawProgram::DeltaDot] = -in.dampingVelocity.dot(in.normal);  // positive approaching
    v[NormalLawProgram::Radius] = in.effectiveRadius;
    v[NormalLawProgram::YoungsModulus] = p.youngsModulus;
    v[NormalLawProgram::ShearModulus] = p.shearModulus;
    v[NormalLawProgram::Mass] = in.effectiveMass;
    v[NormalLawProgram::Restitution] = p.restitution;
    v[NormalLawProgram::Beta] = -p.zeta;
}

/** The first part of one contact's evaluation (demBeginContact) with the scene's normal law. */
__attribute__((always_inline)) inline void beginContact(const DemContactParameters& p, const DemContactInput& in, OpenMM::Vec3& xi,
                                                        double historyDt, DemContactOutput& r, DemContactTrial& t) {
    if (p.normalLaw == DEM_NORMAL_CUSTOM) {
        double v[NormalLawProgram::NumVariables];
        normalLawVariables(p, in, v);
        // the whole normal force is the user's; a NaN comes back in normalForce for the caller to report
        demBeginContact(&p, &in, p.customLaw->evaluate(v), 0.0, 0.0, -1.0, &xi, historyDt, &r, &t);
    }
    else
        demBeginContactBuiltIn(&p, &in, &xi, historyDt, &r, &t);
}

/** Between the first part and the last (demMeasureContact). */
__attribute__((always_inline)) inline void measureContact(const DemContactParameters& p, DemContactTrial& t) {
    demMeasureContact(&p, &t);
}

/** The second part (demFinishContact), after beginContact and measureContact. */
__attribute__((always_inline)) inline void finishContact(const DemContactParameters& p, const DemContactInput& in, OpenMM::Vec3& xi,
                                                         double historyDt, double guardDt, DemContactOutput& r, DemContactTrial& t) {
    demFinishContact(&p, &in, &xi, historyDt, guardDt, &r, &t);
}

/** One contact evaluated by the scene's laws: beginContact, then finishContact. */
__attribute__((always_inline)) inline DemContactOutput evaluateContact(const DemContactParameters& p, const DemContactInput& in, OpenMM::Vec3& xi,
                                        double historyDt, double guardDt) {
    DemContactOutput r;
    DemContactTrial t;
    beginContact(p, in, xi, historyDt, r, t);
    measureContact(p, t);
    finishContact(p, in, xi, historyDt, guardDt, r, t);
    return r;
}

} // namespace ContactLaws
} // namespace OpenMMDem

#endif
