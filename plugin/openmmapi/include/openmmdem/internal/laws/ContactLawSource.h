/*
 * The contact laws of DemForce, written once for every platform.
 *
 * This file is plain C over a small vector type (DEM_REAL3) and a few macros, so that the same text is
 * compiled as C++ by the CPU engine (through ContactLaws.h, which defines the macros and includes it
 * inside a namespace) and as OpenMM common kernel code (OpenCL or CUDA), where it is pasted into the
 * kernel source after the definitions of `real`, `real3`, `make_real3` and `DEVICE` that OpenMM's
 * compute framework provides.  It therefore holds no references, templates, classes, includes or
 * standard-library calls: only functions of values and pointers, structs and integer constants.
 *
 * Units are whatever the caller uses consistently (OpenMM's nm, ps, Da, kJ/mol in this plugin).
 *
 * A contact model is one law of each family, chosen per scene by an integer constant and dispatched by a
 * switch on a run-constant value (the same branch every time: no virtual call, nothing to mispredict):
 *   normal      the elastic normal force and the contact stiffness S = dF/ddelta it implies
 *   damping     the normal dashpot coefficient from the restitution and S
 *   tangential  the tangential spring constant and dashpot coefficient
 *   rolling     the lever arm of the rolling-friction torque
 *   cohesion    a pull that acts across a gap as well as in contact: a pendular liquid bridge
 * Adding a law is one function here, one constant of its family, one case in the family's switch and
 * one Python name; the pair and wall loops of the engine do not change.
 */

#ifndef DEM_REAL
/* OpenMM common kernel code: the compute framework has defined real, real3, make_real3 and DEVICE. */
#define DEM_REAL real
#define DEM_REAL3 real3
#define DEM_MAKE3(x, y, z) make_real3(x, y, z)
#define DEM_FN DEVICE static inline
#define DEM_SQRT(x) sqrt(x)
#define DEM_FMAX(a, b) fmax(a, b)
#define DEM_FMIN(a, b) fmin(a, b)
#define DEM_X(v) (v).x
#define DEM_Y(v) (v).y
#define DEM_Z(v) (v).z
#endif

#ifndef DEM_PARAMETERS_EXTRA
#define DEM_PARAMETERS_EXTRA
#endif

/* Laws of each family (the values are stored in DemForce and its XML; never renumber them). */
enum { DEM_NORMAL_LINEAR = 0, DEM_NORMAL_HERTZ = 1, DEM_NORMAL_CUSTOM = 2 };
enum { DEM_DAMPING_EQ12 = 0, DEM_DAMPING_HERTZ_MINDLIN = 1 };
enum { DEM_TANGENTIAL_LINEAR = 0, DEM_TANGENTIAL_MINDLIN = 1 };
enum { DEM_ROLLING_CONTACT_CIRCLE = 0, DEM_ROLLING_FIXED_ARM = 1 };
enum { DEM_COHESION_NONE = 0, DEM_COHESION_WILLETT = 1 };

/* ------------------------------------------------------------------ vector helpers
 * Spelled out component by component in a fixed order, so that every language rounds alike. */
DEM_FN DEM_REAL3 demAdd(DEM_REAL3 a, DEM_REAL3 b) { return DEM_MAKE3(DEM_X(a) + DEM_X(b), DEM_Y(a) + DEM_Y(b), DEM_Z(a) + DEM_Z(b)); }
DEM_FN DEM_REAL3 demSub(DEM_REAL3 a, DEM_REAL3 b) { return DEM_MAKE3(DEM_X(a) - DEM_X(b), DEM_Y(a) - DEM_Y(b), DEM_Z(a) - DEM_Z(b)); }
DEM_FN DEM_REAL3 demScale(DEM_REAL3 a, DEM_REAL s) { return DEM_MAKE3(DEM_X(a) * s, DEM_Y(a) * s, DEM_Z(a) * s); }
DEM_FN DEM_REAL3 demNeg(DEM_REAL3 a) { return DEM_MAKE3(-DEM_X(a), -DEM_Y(a), -DEM_Z(a)); }
DEM_FN DEM_REAL demDot(DEM_REAL3 a, DEM_REAL3 b) { return DEM_X(a) * DEM_X(b) + DEM_Y(a) * DEM_Y(b) + DEM_Z(a) * DEM_Z(b); }
DEM_FN DEM_REAL3 demCross(DEM_REAL3 a, DEM_REAL3 b) {
    return DEM_MAKE3(DEM_Y(a) * DEM_Z(b) - DEM_Z(a) * DEM_Y(b), DEM_Z(a) * DEM_X(b) - DEM_X(a) * DEM_Z(b),
                     DEM_X(a) * DEM_Y(b) - DEM_Y(a) * DEM_X(b));
}

/* ------------------------------------------------------------------ data of one contact */

/** Run-constant parameters of a contact between two materials (or a material and a wall's). */
typedef struct {
    int normalLaw, dampingLaw, tangentialLaw, rollingLaw;
    DEM_REAL stiffness;               /* linear normal: k */
    DEM_REAL tangentialStiffness;     /* linear tangential: k_t */
    DEM_REAL tangentialDampingRatio;  /* linear tangential: eta_t / eta_n */
    DEM_REAL youngsModulus;           /* Hertz: E* = 1/((1-nu1^2)/E1 + (1-nu2^2)/E2) */
    DEM_REAL shearModulus;            /* Mindlin: G* = 1/(2(2-nu1)(1+nu1)/E1 + 2(2-nu2)(1+nu2)/E2) */
    DEM_REAL restitution;             /* e */
    DEM_REAL zeta;                    /* -beta = -ln e / sqrt(ln^2 e + pi^2), 0 for e = 1 */
    DEM_REAL friction;                /* mu, 0 = no tangential force */
    DEM_REAL rollingFriction;         /* mu_r, 0 = no rolling friction */
    int includeNormalSpring;          /* 0 when a CustomNonbondedForce applies the elastic part */
    int cohesionLaw;                  /* DEM_COHESION_NONE: no bridge between these materials */
    DEM_REAL bridgeVolume;            /* Willett: V, the liquid volume of one bridge */
    DEM_REAL bridgeForceScale;        /* Willett: 2 pi gamma cos(theta), times R = 2 R* gives the contact force */
    DEM_REAL ruptureDistance;         /* Lian: S_c = (1 + theta/2) V^(1/3) */
    DEM_REAL bridgeViscosity;         /* 6 pi mu_l of the liquid's squeeze-film force, 0 = none */
    DEM_REAL minimumSeparationRatio;  /* the viscous force's gap is at least this times R* */
    DEM_PARAMETERS_EXTRA
} DemContactParameters;

/** Geometry and kinematics of one contact, seen from body i; body j is a sphere or a wall. */
typedef struct {
    DEM_REAL3 normal;                 /* unit vector from j towards i */
    DEM_REAL overlap;                 /* delta > 0 */
    DEM_REAL armI, armJ;              /* centre to contact point (armJ = 0 for a wall) */
    DEM_REAL effectiveMass;           /* m* (m_i against a wall) */
    DEM_REAL effectiveRadius;         /* R* (r_i against a wall) */
    DEM_REAL circleDistance;          /* centre distance (spheres) or centre-to-wall distance */
    DEM_REAL radiusI, radiusJ;        /* radii; radiusJ < 0 for a wall */
    DEM_REAL3 historyVelocity;        /* relative velocity of the contact point (i minus j), half step */
    DEM_REAL3 dampingVelocity;        /* the same with the velocities the dashpots are fed */
    DEM_REAL3 relativeSpin;           /* omega_i - omega_j (dashpot-fed values) */
    DEM_REAL rollingInverseInertia;   /* 1/I_i + 1/I_j (1/I_i for a wall) */
} DemContactInput;

/**
 * What one contact gives: forces, torques, stored energy and the energy each dissipative term takes out
 * over this step (historyDt; zero when the state is only looked at): each term is the work of that force
 * against the relative motion it opposes, with the velocities the dashpots are fed.  The tangential force's
 * work counts as sliding in a step where the Coulomb limit holds it and as tangential damping otherwise; the
 * latter includes the work stored in a sticking contact's spring (returned if it unloads, lost when the
 * contact slides or ends).  With the normal springs' energy, these terms close the energy balance.
 */
typedef struct {
    DEM_REAL3 forceOnI, torqueOnI, torqueOnJ;
    DEM_REAL normalForce;       /* signed total normal force (elastic part included even if not applied) */
    DEM_REAL energy;            /* elastic normal energy of the part this force applies */
    DEM_REAL normalDamping, tangentialDamping, sliding, rolling;  /* energy dissipated this step */
} DemContactOutput;

/* ------------------------------------------------------------------ normal family */

/** Linear spring (the paper): F = k delta, S = k, energy k delta^2 / 2. */
DEM_FN DEM_REAL demNormalLinear(const DemContactParameters* p, DEM_REAL delta, DEM_REAL* stiffnessOut, DEM_REAL* energyOut) {
    DEM_REAL spring = p->stiffness * delta;
    *stiffnessOut = p->stiffness;
    *energyOut = 0.5 * spring * delta;
    return spring;
}

/** Hertz: F = 4/3 E* sqrt(R*) delta^(3/2), S = 2 E* sqrt(R* delta), energy 2/5 F delta; root = sqrt(R* delta)
    (delta^(3/2) as delta times a square root, and the root shared with Mindlin's tangential stiffness). */
DEM_FN DEM_REAL demNormalHertz(const DemContactParameters* p, DEM_REAL delta, DEM_REAL root,
                               DEM_REAL* stiffnessOut, DEM_REAL* energyOut) {
    DEM_REAL s = 2.0 * p->youngsModulus * root;
    DEM_REAL spring = (2.0 / 3.0) * s * delta;
    *stiffnessOut = s;
    *energyOut = 0.4 * spring * delta;
    return spring;
}

/* ------------------------------------------------------------------ damping family */

/** Normal dashpot coefficient eta (force = -eta v_n) for contact stiffness s. */
DEM_FN DEM_REAL demDampingCoefficient(const DemContactParameters* p, DEM_REAL effectiveMass, DEM_REAL s) {
    switch (p->dampingLaw) {
    case DEM_DAMPING_HERTZ_MINDLIN:
        /* 2 sqrt(5/6) (-beta) sqrt(S_n m*) (Tsuji et al.; EDEM, LIGGGHTS "hertz") */
        return 1.8257418583505538 * p->zeta * DEM_SQRT(effectiveMass * s);
    default:
        /* Eq. 12: 2 zeta sqrt(m* k) */
        return 2.0 * p->zeta * DEM_SQRT(effectiveMass * s);
    }
}

/* ------------------------------------------------------------------ tangential family */

/** Tangential spring constant and dashpot coefficient; etaN is the normal dashpot's coefficient, root
    sqrt(R* delta) where the normal law has computed it (negative: not computed). */
DEM_FN DEM_REAL demTangentialStiffness(const DemContactParameters* p, const DemContactInput* in, DEM_REAL etaN, DEM_REAL root,
                                       DEM_REAL* etaT) {
    switch (p->tangentialLaw) {
    case DEM_TANGENTIAL_MINDLIN: {
        /* Mindlin, no-slip: k_t = S_t = 8 G* sqrt(R* delta), dashpot 2 sqrt(5/6) (-beta) sqrt(S_t m*) */
        DEM_REAL st = 8.0 * p->shearModulus * (root >= 0.0 ? root : DEM_SQRT(in->effectiveRadius * in->overlap));
        *etaT = 1.8257418583505538 * p->zeta * DEM_SQRT(in->effectiveMass * st);
        return st;
    }
    default:
        *etaT = p->tangentialDampingRatio * etaN;
        return p->tangentialStiffness;
    }
}

/* ------------------------------------------------------------------ rolling family */

/** Radius of the contact circle of the overlap (two spheres, or a sphere and a plane when radiusJ < 0). */
DEM_FN DEM_REAL demContactCircleRadius(DEM_REAL d, DEM_REAL ri, DEM_REAL rj) {
    DEM_REAL x = rj < 0.0 ? d : (d * d + ri * ri - rj * rj) / (2.0 * d);
    return DEM_SQRT(DEM_FMAX(ri * ri - x * x, 0.0));
}

/** Lever of the rolling-friction torque (already times mu_r). */
DEM_FN DEM_REAL demRollingArm(const DemContactParameters* p, const DemContactInput* in) {
    switch (p->rollingLaw) {
    case DEM_ROLLING_FIXED_ARM:
        /* a rolling-friction coefficient times R* (CDT, many codes) */
        return p->rollingFriction * in->effectiveRadius;
    default:
        /* Xu et al. (the paper's Eq. 4): the contact circle's radius */
        return p->rollingFriction * demContactCircleRadius(in->circleDistance, in->radiusI, in->radiusJ);
    }
}

/* ------------------------------------------------------------------ cohesion family
 * A pendular liquid bridge (Willett et al. 2000, the simple closed form; rupture distance after Lian et
 * al. 1993, as MercuryDPM's LiquidBridgeWillet).  The bridge forms when the bodies touch and pulls until
 * the surface separation S exceeds ruptureDistance; whether it exists is the caller's contact history.
 * It acts beside the contact law, not inside it: the Coulomb and rolling limits stay the compressive
 * force of the solids (which the pull raises through the overlap it causes). */

/** Willett's capillary force (> 0, attractive) at surface separation S; the contact value for S <= 0:
    F = 2 pi R gamma cos(theta) / (1 + 2.1 s + 10 s^2), s = (S/2) sqrt(R/V), R = 2 R*. */
DEM_FN DEM_REAL demCapillaryForce(const DemContactParameters* p, DEM_REAL separation, DEM_REAL effectiveRadius) {
    const DEM_REAL R = 2.0 * effectiveRadius;
    const DEM_REAL s = 0.5 * DEM_FMAX(separation, 0.0) * DEM_SQRT(R / p->bridgeVolume);
    return p->bridgeForceScale * R / (1.0 + s * (2.1 + 10.0 * s));
}

/** What a bridge gives: the signed normal force on i (negative: towards j) and the work each of its
    forces did against the relative motion over this step (historyDt; zero when only looked at). */
typedef struct {
    DEM_REAL normalForce;
    DEM_REAL capillaryWork, viscousWork;
} DemBridgeOutput;

/**
 * The force of an existing bridge on body i along in->normal: the capillary pull and, with a viscosity,
 * the liquid's squeeze-film force 6 pi mu_l R*^2 v_n / S (S at least minimumSeparationRatio R*), which
 * opposes the normal relative velocity (the dashpot-fed one).  The capillary work is counted as the
 * tangential spring's is: the pull's work against the motion, returned while the bodies approach and
 * lost, over one pull-off, as the integral of the law up to the rupture distance.
 */
DEM_FN DemBridgeOutput demEvaluateBridge(const DemContactParameters* p, const DemContactInput* in, DEM_REAL historyDt) {
    DemBridgeOutput b;
    const DEM_REAL separation = -in->overlap;
    const DEM_REAL vn = demDot(in->dampingVelocity, in->normal);   /* > 0 separating */
    const DEM_REAL pull = demCapillaryForce(p, separation, in->effectiveRadius);
    DEM_REAL viscous = 0.0;
    if (p->bridgeViscosity > 0.0) {
        const DEM_REAL gap = DEM_FMAX(separation, p->minimumSeparationRatio * in->effectiveRadius);
        viscous = p->bridgeViscosity * in->effectiveRadius * in->effectiveRadius * vn / gap;
    }
    b.normalForce = -pull - viscous;
    b.capillaryWork = pull * vn * historyDt;
    b.viscousWork = viscous * vn * historyDt;
    return b;
}

/* ------------------------------------------------------------------ one contact */

/** What the first part of a contact's evaluation (demBeginContact) leaves for the second (demFinishContact). */
typedef struct {
    DEM_REAL3 force;        /* the applied normal force, then the total */
    DEM_REAL3 ft;           /* the tangential force before the Coulomb limit */
    DEM_REAL3 vtDamping;    /* the dashpot-fed tangential velocity */
    DEM_REAL compressive;   /* the normal force the Coulomb and rolling limits use */
    DEM_REAL kt, etaT, ftLen;
} DemContactTrial;

/**
 * The first part of one contact's evaluation: the normal force and, with friction, the tangential spring
 * rotated and advanced and the tangential force it gives before the Coulomb limit.  elastic is the elastic
 * normal force (the normal law's), stiffness its contact stiffness, energy its stored energy; for
 * DEM_NORMAL_CUSTOM, elastic is the whole normal force of the user's law and the dashpot is off.  xi is the
 * tangential spring (in: last committed value, out: the value after this step, once demFinishContact has
 * applied the limit); historyDt is the time over which it advances (0 when the state is only looked at).
 * root is sqrt(R* delta) where the normal law computed it (Hertz), for the Mindlin tangential law; negative
 * if not.  The parts (this one, demMeasureContact, demFinishContact) are separate so that a loop over many
 * contacts can run each part over several of them in turn: each part's chain of square roots and divisions
 * is then overlapped with other contacts'.
 */
DEM_FN void demBeginContact(const DemContactParameters* p, const DemContactInput* in, DEM_REAL elastic, DEM_REAL stiffness,
                            DEM_REAL energy, DEM_REAL root, DEM_REAL3* xi, DEM_REAL historyDt, DemContactOutput* r,
                            DemContactTrial* t) {
    const DEM_REAL3 n = in->normal;
    const DEM_REAL eta = p->normalLaw == DEM_NORMAL_CUSTOM ? 0.0 : demDampingCoefficient(p, in->effectiveMass, stiffness);
    const DEM_REAL vn = demDot(in->dampingVelocity, n);
    const DEM_REAL damping = -eta * vn;
    r->normalForce = elastic + damping;
    const DEM_REAL applied = (p->includeNormalSpring ? elastic : 0.0) + damping;
    r->energy = p->includeNormalSpring && p->normalLaw != DEM_NORMAL_CUSTOM ? energy : 0.0;
    r->normalDamping = eta * vn * vn * historyDt;
    r->tangentialDamping = 0.0;
    r->sliding = 0.0;
    r->rolling = 0.0;
    /* Coulomb and rolling limits use the compressive part only: a tensile dashpot tail must not keep
       friction acting as the spheres separate. */
    t->compressive = DEM_FMAX(r->normalForce, 0.0);
    t->force = demScale(n, applied);
    if (p->friction > 0.0) {
        t->kt = demTangentialStiffness(p, in, eta, root, &t->etaT);
        /* Rotate the stored spring into the current tangent plane, keeping its length. */
        DEM_REAL len2 = demDot(*xi, *xi);
        if (len2 > 0.0) {
            DEM_REAL3 tangent = demSub(*xi, demScale(n, demDot(*xi, n)));
            DEM_REAL tlen2 = demDot(tangent, tangent);
            *xi = tlen2 > 0.0 ? demScale(tangent, DEM_SQRT(len2 / tlen2)) : DEM_MAKE3(0.0, 0.0, 0.0);
        }
        const DEM_REAL3 vtHistory = demSub(in->historyVelocity, demScale(n, demDot(in->historyVelocity, n)));
        t->vtDamping = demSub(in->dampingVelocity, demScale(n, vn));
        *xi = demAdd(*xi, demScale(vtHistory, historyDt));
        /* F_t = -k_t xi - eta_t v_t with the current k_t (Mindlin: xi is rescaled only at the cap). */
        t->ft = demSub(demScale(*xi, -t->kt), demScale(t->vtDamping, t->etaT));
    }
}

/** Between demBeginContact and demFinishContact: the length of the tangential force before the Coulomb
    limit (on its own, so that a loop over many contacts has their square roots in a row). */
DEM_FN void demMeasureContact(const DemContactParameters* p, DemContactTrial* t) {
    if (p->friction > 0.0)
        t->ftLen = DEM_SQRT(demDot(t->ft, t->ft));
}

/**
 * The last part of one contact's evaluation (after demBeginContact and demMeasureContact): the Coulomb limit
 * on the tangential force, the torques and rolling friction, and the dissipated energies.  guardDt is the step that keeps
 * rolling friction from reversing the spin.
 */
DEM_FN void demFinishContact(const DemContactParameters* p, const DemContactInput* in, DEM_REAL3* xi, DEM_REAL historyDt,
                             DEM_REAL guardDt, DemContactOutput* r, DemContactTrial* t) {
    const DEM_REAL3 n = in->normal;
    DEM_REAL3 torqueI = DEM_MAKE3(0.0, 0.0, 0.0), torqueJ = DEM_MAKE3(0.0, 0.0, 0.0);
    if (p->friction > 0.0) {
        DEM_REAL3 ft = t->ft;
        const DEM_REAL ftLen = t->ftLen;
        const DEM_REAL cap = p->friction * t->compressive;
        const int slides = ftLen > cap;
        if (slides) {
            ft = ftLen > 0.0 ? demScale(ft, cap / ftLen) : DEM_MAKE3(0.0, 0.0, 0.0);
            *xi = demScale(demAdd(ft, demScale(t->vtDamping, t->etaT)), -1.0 / t->kt);
        }
        const DEM_REAL lost = -demDot(ft, t->vtDamping) * historyDt;
        if (slides)
            r->sliding = lost;
        else
            r->tangentialDamping = lost;
        t->force = demAdd(t->force, ft);
        /* The contact point lies at -armI n from i and +armJ n from j. */
        torqueI = demCross(demScale(n, -in->armI), ft);
        torqueJ = demCross(demScale(n, in->armJ), demNeg(ft));
    }
    const DEM_REAL compressive = t->compressive;
    if (p->rollingFriction > 0.0 && compressive > 0.0) {
        const DEM_REAL arm = demRollingArm(p, in);
        const DEM_REAL3 w = demSub(in->relativeSpin, demScale(n, demDot(in->relativeSpin, n)));
        const DEM_REAL wLen = DEM_SQRT(demDot(w, w));
        if (arm > 0.0 && wLen > 0.0) {
            DEM_REAL magnitude = compressive * arm;
            /* Never reverse the relative rolling within one step. */
            if (guardDt > 0.0)
                magnitude = DEM_FMIN(magnitude, wLen / (guardDt * in->rollingInverseInertia));
            const DEM_REAL3 m = demScale(w, -magnitude / wLen);
            torqueI = demAdd(torqueI, m);
            torqueJ = demSub(torqueJ, m);
            r->rolling = magnitude * wLen * historyDt;
        }
    }
    r->forceOnI = t->force;
    r->torqueOnI = torqueI;
    r->torqueOnJ = torqueJ;
}

/** Evaluate one contact: demBeginContact, demMeasureContact and demFinishContact in one call (their arguments as there). */
DEM_FN DemContactOutput demEvaluateContactRoot(const DemContactParameters* p, const DemContactInput* in, DEM_REAL elastic,
                                               DEM_REAL stiffness, DEM_REAL energy, DEM_REAL root, DEM_REAL3* xi,
                                               DEM_REAL historyDt, DEM_REAL guardDt) {
    DemContactOutput r;
    DemContactTrial t;
    demBeginContact(p, in, elastic, stiffness, energy, root, xi, historyDt, &r, &t);
    demMeasureContact(p, &t);
    demFinishContact(p, in, xi, historyDt, guardDt, &r, &t);
    return r;
}

/** demEvaluateContactRoot for a normal law that has not computed sqrt(R* delta) (a user's law). */
DEM_FN DemContactOutput demEvaluateContactWith(const DemContactParameters* p, const DemContactInput* in, DEM_REAL elastic,
                                               DEM_REAL stiffness, DEM_REAL energy, DEM_REAL3* xi, DEM_REAL historyDt,
                                               DEM_REAL guardDt) {
    return demEvaluateContactRoot(p, in, elastic, stiffness, energy, -1.0, xi, historyDt, guardDt);
}

/** demBeginContact with a built-in normal law (linear or Hertz). */
DEM_FN void demBeginContactBuiltIn(const DemContactParameters* p, const DemContactInput* in, DEM_REAL3* xi, DEM_REAL historyDt,
                                   DemContactOutput* r, DemContactTrial* t) {
    DEM_REAL stiffness, energy, elastic, root = -1.0;
    switch (p->normalLaw) {
    case DEM_NORMAL_HERTZ:
        root = DEM_SQRT(in->effectiveRadius * in->overlap);
        elastic = demNormalHertz(p, in->overlap, root, &stiffness, &energy);
        break;
    default:
        elastic = demNormalLinear(p, in->overlap, &stiffness, &energy);
        break;
    }
    demBeginContact(p, in, elastic, stiffness, energy, root, xi, historyDt, r, t);
}

/** Evaluate one contact with a built-in normal law (linear or Hertz). */
DEM_FN DemContactOutput demEvaluateContact(const DemContactParameters* p, const DemContactInput* in, DEM_REAL3* xi,
                                           DEM_REAL historyDt, DEM_REAL guardDt) {
    DemContactOutput r;
    DemContactTrial t;
    demBeginContactBuiltIn(p, in, xi, historyDt, &r, &t);
    demMeasureContact(p, &t);
    demFinishContact(p, in, xi, historyDt, guardDt, &r, &t);
    return r;
}
