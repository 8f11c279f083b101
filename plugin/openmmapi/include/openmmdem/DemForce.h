#ifndef OPENMMDEM_DEMFORCE_H_
#define OPENMMDEM_DEMFORCE_H_

#include "openmm/Context.h"
#include "openmm/Force.h"
#include "openmm/Vec3.h"
#include <string>
#include <vector>

namespace OpenMMDem {

/** Contact statistics of a DemForce in a Context (diagnostics). */
struct DemContactStatistics {
    int pairContacts = 0, wallFaceContacts = 0, wallEdgeContacts = 0, wallVertexContacts = 0;
    /** wall contacts dropped because a connected element held the same contact (the paper's
     * "double contacts on connected parallel elements"), counted since the Context was created */
    long long duplicateWallContactsRemoved = 0;
    long long neighborListBuilds = 0;
    /** largest particle-particle or particle-wall overlap in nm, in the last evaluation */
    double maxOverlap = 0.0;
    /** tangential springs the engine keeps (0 in a frictionless scene: no history is modelled) */
    long long tangentialHistorySlots = 0;
    /** energy (kJ/mol) dissipated since the start by the normal dashpots, the tangential dashpots of sticking
     * contacts, sliding friction and rolling friction, particle pairs and walls together; counted once per
     * step, from the step's own force evaluation, and carried through checkpoints */
    double dissipatedNormalDamping = 0.0, dissipatedTangentialDamping = 0.0, dissipatedSliding = 0.0, dissipatedRolling = 0.0;
    int liquidBridges = 0;   // bridges (pairs and walls) in the last evaluation, touching or across a gap
    // the work of the bridges' capillary and viscous forces against the relative motion since the start
    double dissipatedCapillary = 0.0, dissipatedBridgeViscous = 0.0;
    /** GPU platforms only (0 elsewhere), since the Context was made: DemIntegrator steps taken, kernel
     * launches, buffer clears, host-to-device uploads and device-to-host downloads of the DEM kernels */
    long long deviceSteps = 0, deviceLaunches = 0, deviceClears = 0, deviceUploads = 0, deviceDownloads = 0;
};

/**
 * Contact forces between spherical granules, and between granules and triangle-mesh walls.
 *
 * Units are OpenMM's: nm, ps, Da, kJ/mol.  The Python package (openmmdem) converts from SI.
 *
 * Particle–particle contacts: a contact exists while the overlap delta = r_i + r_j - d > 0.
 * Forces on particle i (n points from j to i, v_n = relative normal velocity, negative approaching):
 *   - elastic normal spring k*delta (by default; with setIncludeNormalSpring(false) a
 *     CustomNonbondedForce built alongside carries it, and this force only evaluates k*delta
 *     for the Coulomb and rolling limits);
 *   - normal dashpot -eta*v_n with eta = 2*zeta*sqrt(m* k), zeta = -ln(e)/sqrt(pi^2 + ln(e)^2)
 *     (Eq. 12 of Watson et al.) and m* = m_i m_j/(m_i+m_j).  The contact ends when delta returns to
 *     zero; the dashpot may then make the normal force slightly tensile (that is what Eq. 12 assumes);
 *   - tangential spring–slider: a displacement xi accumulated from the relative tangential velocity at
 *     the contact point, rotated into the current tangent plane each step, F_t = -k_t xi - eta_t v_t,
 *     capped at mu*max(F_n, 0) (xi rescaled to the cap when sliding);
 *   - rolling friction after Xu et al. (Eq. 4): a torque of magnitude F_n * arm opposing the relative
 *     rolling, where arm is the contact-circle radius (RollingContactCircle) or rolling_friction times
 *     the effective radius (RollingFixedArm), scaled by rolling_friction in the first case; limited so
 *     that it never reverses the relative spin within a step.
 * Triangle walls use the same laws with m* = m_i, found by closest-feature tests (face, edge, vertex)
 * on each triangle, with a local-minimum rule so that a sphere on a seam of a mesh gets exactly one
 * contact (see WallContacts.h).
 *
 * With ContactHertzMindlin (setContactModel) the normal spring is Hertz's, F = 4/3 E* sqrt(R*) delta^(3/2),
 * with the dashpot -2 sqrt(5/6) beta sqrt(S_n m*) ddelta/dt, S_n = 2 E* sqrt(R* delta), beta = -zeta, and the
 * tangential spring Mindlin's, k_t = 8 G* sqrt(R* delta), with the dashpot -2 sqrt(5/6) beta sqrt(k_t m*) v_t
 * (as EDEM and LIGGGHTS "hertz tangential history"); E* and G* come from each material's Young's modulus and
 * Poisson ratio (setMaterialElasticity), R* = r_i r_j/(r_i+r_j) (r_i for a wall).  The stiffness arguments
 * are then unused.  setNormalLaw replaces the normal force (elastic and damping) by an expression.
 *
 * Contact history (tangential springs) advances only from DemIntegrator, once per step; DemForce
 * requires DemIntegrator in the same Context.
 */
class DemForce : public OpenMM::Force {
public:
    enum RollingModel {
        /** arm = rolling_friction * contact-circle radius of the overlap (rolling_friction = 1: Eq. 4 as the paper). */
        RollingContactCircle = 0,
        /** arm = rolling_friction * effective radius (a rolling-friction coefficient, as in many codes). */
        RollingFixedArm = 1
    };
    enum ContactModel {
        /** linear spring-dashpot (the paper's): stiffness k, Eq. 12 dashpot, linear spring-slider */
        ContactLinear = 0,
        /** Hertz-Mindlin from each material's Young's modulus and Poisson ratio */
        ContactHertzMindlin = 1
    };
    /**
     * @param stiffness  normal spring constant k in kJ/mol/nm^2 (1 N/m = 602.214 kJ/mol/nm^2)
     */
    explicit DemForce(double stiffness = 6.02214076e6);
    double getStiffness() const { return stiffness; }
    void setStiffness(double k);
    /** Tangential spring constant k_t in kJ/mol/nm^2; a value <= 0 means 2/7 of the normal stiffness (the default). */
    double getTangentialStiffness() const { return tangentialStiffness; }
    void setTangentialStiffness(double kt) { tangentialStiffness = kt; }
    /** eta_t / eta_n: tangential dashpot as a fraction of the normal one (default 0). */
    double getTangentialDampingRatio() const { return tangentialDampingRatio; }
    void setTangentialDampingRatio(double ratio);
    ContactModel getContactModel() const { return contactModel; }
    void setContactModel(ContactModel model);
    /**
     * The whole normal force (elastic and damping), in kJ/mol/nm, as a Lepton expression of delta (overlap,
     * nm), ddelta (d delta/dt, nm/ps, positive approaching), R (effective radius, nm), E and G (effective
     * moduli E*, G*, kJ/mol/nm^3), m (effective mass, Da), e (restitution) and beta (ln e / sqrt(ln^2 e +
     * pi^2)); positive pushes the bodies apart.  An empty string (the default) uses the contact model's own
     * normal law.  The contact model still gives the tangential and rolling laws, and the Coulomb and
     * rolling limits use this law's compressive value.  Not with getIncludeNormalSpring() false.
     */
    const std::string& getNormalLaw() const { return normalLaw; }
    void setNormalLaw(const std::string& expression);
    RollingModel getRollingModel() const { return rollingModel; }
    void setRollingModel(RollingModel model) { rollingModel = model; }
    /** If true (the default) this force also computes the elastic normal spring between particles (the
     * "native" path); false when a CustomNonbondedForce in the same System carries it. */
    bool getIncludeNormalSpring() const { return includeNormalSpring; }
    void setIncludeNormalSpring(bool include) { includeNormalSpring = include; }
    /** Neighbour-list factor k_ab: list cutoff a = k_ab * (2 r_max), the paper's a = k_ab b (default 1.5). */
    double getNeighborListFactor() const { return neighborListFactor; }
    void setNeighborListFactor(double kab);
    /** If true, a moving wall's velocity is taken at the contact point; false (default, the paper) at the
     * element's reference point (incentre). */
    bool getWallVelocityAtContactPoint() const { return wallVelocityAtContactPoint; }
    void setWallVelocityAtContactPoint(bool atContact) { wallVelocityAtContactPoint = atContact; }

    // ---- materials ----
    /** Add a material. restitution in (0, 1], friction >= 0, rollingFriction >= 0. Returns its index. */
    int addMaterial(double restitution, double friction, double rollingFriction);
    int getNumMaterials() const { return (int) materials.size(); }
    void getMaterialParameters(int index, double& restitution, double& friction, double& rollingFriction) const;
    void setMaterialParameters(int index, double restitution, double friction, double rollingFriction);
    /** Young's modulus E (kJ/mol/nm^3; 1 Pa = 6.02214e-7 kJ/mol/nm^3) and Poisson ratio nu of a material,
     * for ContactHertzMindlin: E > 0, -1 < nu < 0.5.  Unset (0, 0) until given. */
    void setMaterialElasticity(int index, double youngsModulus, double poissonRatio);
    void getMaterialElasticity(int index, double& youngsModulus, double& poissonRatio) const;
    bool getMaterialHasElasticity(int index) const;
    /** Override the contact parameters of one pair of materials (symmetric). Without an override a pair
     * uses the geometric mean of the two materials' values. */
    void setPairParameters(int material1, int material2, double restitution, double friction, double rollingFriction);
    /** Effective parameters of a pair of materials (the override, or the combining rule). */
    void getPairParameters(int material1, int material2, double& restitution, double& friction, double& rollingFriction) const;
    int getNumPairOverrides() const { return (int) pairOverrides.size(); }
    void getPairOverride(int index, int& material1, int& material2, double& restitution, double& friction, double& rollingFriction) const;
    /**
     * A pendular liquid bridge on a material's surface (Willett et al. 2000, rupture after Lian et al. 1993):
     * volume V of one bridge (nm^3, > 0), surface tension gamma (kJ/mol/nm^2, > 0), contact angle theta
     * (rad, in [0, pi/2)) and the liquid's dynamic viscosity (Da/(nm ps), >= 0; 0: no viscous force).
     * A bridge forms when two particles, or a particle and a wall element, touch, pulls with
     * 2 pi R gamma cos(theta) / (1 + 2.1 s + 10 s^2), s = (S/2) sqrt(R/V), R = 2 R*, and breaks once the
     * surface separation S exceeds (1 + theta/2) V^(1/3).  Two materials share one bridge: an override
     * (setPairLiquidBridge), else the mean of both materials' values, else the one material's that has one.
     */
    void setMaterialLiquidBridge(int index, double volume, double surfaceTension, double contactAngle, double viscosity = 0.0);
    /** The material's own bridge; false (and zeros) when it has none. */
    bool getMaterialLiquidBridge(int index, double& volume, double& surfaceTension, double& contactAngle, double& viscosity) const;
    /** The bridge of one pair of materials (symmetric); volume 0 means no bridge between them. */
    void setPairLiquidBridge(int material1, int material2, double volume, double surfaceTension, double contactAngle, double viscosity = 0.0);
    /** The bridge between two materials (the override, or the rule above); false (and zeros) when none. */
    bool getPairLiquidBridge(int material1, int material2, double& volume, double& surfaceTension, double& contactAngle, double& viscosity) const;
    int getNumPairLiquidBridges() const { return (int) pairBridges.size(); }
    void getPairLiquidBridgeOverride(int index, int& material1, int& material2, double& volume, double& surfaceTension,
                                     double& contactAngle, double& viscosity) const;

    // ---- particles ----
    /** Add a particle: radius in nm, material index. Returns its index (must match the System's order). */
    int addParticle(double radius, int material);
    int getNumParticles() const { return (int) particles.size(); }
    void getParticleParameters(int index, double& radius, int& material) const;
    void setParticleParameters(int index, double radius, int material);

    // ---- triangle meshes ----
    /**
     * Add a triangle mesh wall.
     * @param vertices   reference vertex positions in nm (angle 0 for a rotating mesh)
     * @param triangles  vertex indices, three per triangle (shared vertices: an indexed mesh)
     * @param material   material index of the wall
     * @param stiffness  wall spring constant in kJ/mol/nm^2; <= 0 means the force's stiffness
     * @return the mesh index
     */
    int addMesh(const std::vector<OpenMM::Vec3>& vertices, const std::vector<int>& triangles, int material, double stiffness = 0.0);
    int getNumMeshes() const { return (int) meshes.size(); }
    void getMeshParameters(int index, std::vector<OpenMM::Vec3>& vertices, std::vector<int>& triangles, int& material, double& stiffness) const;
    /**
     * Make a mesh rotate about the line through origin (nm) along axis.  Its speed in revolutions per
     * minute is the context parameter getMeshRpmParameterName(index), default rpm.  A positive speed
     * turns the mesh so that, for axis +y, +x is carried towards +z (a left-handed turn about axis).
     */
    void setMeshRotation(int index, const OpenMM::Vec3& origin, const OpenMM::Vec3& axis, double rpm);
    bool getMeshIsRotating(int index) const;
    void getMeshRotation(int index, OpenMM::Vec3& origin, OpenMM::Vec3& axis, double& rpm) const;
    static std::string getMeshRpmParameterName(int index);

    /** Contact statistics of the last force evaluation in a Context (diagnostics). */
    DemContactStatistics getContactStatistics(OpenMM::Context& context) const;
    /** Torques (kJ/mol) of the last force evaluation in a Context. */
    std::vector<OpenMM::Vec3> getTorques(OpenMM::Context& context) const;
    /**
     * The forces (kJ/mol/nm) this DemForce exerts in the Context's current state, in double precision.
     * On the Reference and CPU platforms they are what State.getForces() reports for the DemForce's force
     * group; on the GPU platforms they come from the DEM kernels' own sums, which hold forces beyond the
     * +-2.1e9 kJ/mol/nm that OpenMM's fixed-point force buffer (and so State.getForces()) can.
     */
    std::vector<OpenMM::Vec3> getContactForces(OpenMM::Context& context) const;
    /**
     * The loads the particles exert on each mesh in the last force evaluation in a Context, in world
     * axes: forces in kJ/mol/nm, and torques in kJ/mol about each mesh's rotation origin (the world
     * origin for a static mesh), the reactions of the rolling-friction couples included.
     */
    void getMeshLoads(OpenMM::Context& context, std::vector<OpenMM::Vec3>& forces, std::vector<OpenMM::Vec3>& torques) const;
    /**
     * The loads on each mesh summed over the steps taken since the Context was created or the sums were
     * last reset (one term per step: its in-step evaluation); returns the number of steps.  Checkpoints
     * carry the sums.
     */
    long long getMeshLoadSums(OpenMM::Context& context, std::vector<OpenMM::Vec3>& forces, std::vector<OpenMM::Vec3>& torques) const;
    /** Start the sums of getMeshLoadSums afresh. */
    void resetMeshLoadSums(OpenMM::Context& context) const;
    /**
     * Copy the materials' and pairs' values (restitution, friction, rolling friction; setMaterialParameters,
     * setPairParameters) to a Context, between steps.  The forces already computed for the Context's
     * current state are kept for the next half kick, as a run built with the new values and resumed from a
     * checkpoint of this state would keep them; the new values act from the next evaluation on.  Anything
     * else (particles, meshes, stiffnesses, models) cannot change in a Context: an error says which.
     */
    void updateParametersInContext(OpenMM::Context& context);

    bool usesPeriodicBoundaryConditions() const { return false; }

    struct LiquidBridgeInfo { double volume = 0.0, surfaceTension = 0.0, contactAngle = 0.0, viscosity = 0.0; };
    struct MaterialInfo { double restitution, friction, rollingFriction, youngsModulus = 0.0, poissonRatio = 0.0; LiquidBridgeInfo bridge; };
    struct PairBridge { int material1, material2; LiquidBridgeInfo bridge; };
    struct PairOverride { int material1, material2; MaterialInfo params; };
    struct ParticleInfo { double radius; int material; };
    struct MeshInfo {
        std::vector<OpenMM::Vec3> vertices;
        std::vector<int> triangles;
        int material;
        double stiffness;
        bool rotating = false;
        OpenMM::Vec3 origin, axis;
        double rpm = 0.0;
    };
protected:
    OpenMM::ForceImpl* createImpl() const;
private:
    void checkMaterial(int material) const;
    static void checkMaterialValues(double restitution, double friction, double rollingFriction);
    static LiquidBridgeInfo checkedBridge(const std::string& what, double volume, double surfaceTension, double contactAngle,
                                          double viscosity, bool allowNone);
    double stiffness, tangentialStiffness, tangentialDampingRatio, neighborListFactor;
    RollingModel rollingModel;
    ContactModel contactModel = ContactLinear;
    std::string normalLaw;
    bool includeNormalSpring, wallVelocityAtContactPoint;
    std::vector<MaterialInfo> materials;
    std::vector<PairOverride> pairOverrides;
    std::vector<PairBridge> pairBridges;
    std::vector<ParticleInfo> particles;
    std::vector<MeshInfo> meshes;
};

} // namespace OpenMMDem

#endif
