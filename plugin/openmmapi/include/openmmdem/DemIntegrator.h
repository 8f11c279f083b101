#ifndef OPENMMDEM_DEMINTEGRATOR_H_
#define OPENMMDEM_DEMINTEGRATOR_H_

#include "openmm/Integrator.h"
#include "openmm/Kernel.h"
#include "openmm/Vec3.h"
#include <vector>

namespace OpenMMDem {

/**
 * Velocity-Verlet integration of translation and rotation of spherical granules (I = 2/5 m r^2),
 * with gravity as a constant body acceleration, for a System holding one DemForce.
 *
 * Each step: half kick of v and omega with the forces and torques of the end of the previous step,
 * drift of positions, rotation of moving meshes to their new angle, one force evaluation, commit of
 * the contact history (the only place it advances), second half kick.  Velocities reported by the
 * Context are full-step velocities (no time offset).
 *
 * The dashpots need the velocity at the end of the step, which is not known yet when forces are
 * evaluated.  DampingHalfStep feeds them the half-step velocity (LIGGGHTS' scheme: restitution biased
 * low at large steps); DampingPredicted (default) feeds v_half + dt/2 a(t), which removes most of the
 * bias.  The tangential spring always advances with the half-step (mid-point) velocity.
 *
 * Angular velocities, cached forces and torques, mesh angles and contact history are written by
 * Context::createCheckpoint() and restored by loadCheckpoint(), so a resumed run is bit-identical.
 */
class DemIntegrator : public OpenMM::Integrator {
public:
    enum DampingScheme { DampingHalfStep = 0, DampingPredicted = 1 };
    /**
     * @param stepSize  time step in ps
     * @param gravity   constant acceleration in nm/ps^2 (9.81 m/s^2 = 9.81e-15 nm/ps^2)
     */
    explicit DemIntegrator(double stepSize, const OpenMM::Vec3& gravity = OpenMM::Vec3());
    OpenMM::Vec3 getGravity() const { return gravity; }
    void setGravity(const OpenMM::Vec3& g) { gravity = g; }
    DampingScheme getDampingScheme() const { return dampingScheme; }
    void setDampingScheme(DampingScheme scheme) { dampingScheme = scheme; }
    void step(int steps);
    /** Angular velocities of all particles in rad/ps (requires a Context). */
    std::vector<OpenMM::Vec3> getAngularVelocities() const;
    void setAngularVelocities(const std::vector<OpenMM::Vec3>& omega);
    /** Current angle of a mesh in radians (the package's sense; 0 for a static mesh). */
    double getMeshAngle(int mesh) const;
    void setMeshAngle(int mesh, double angle);
    /** Rotational kinetic energy in kJ/mol. */
    double computeRotationalKineticEnergy();
protected:
    void initialize(OpenMM::ContextImpl& context);
    void cleanup();
    std::vector<std::string> getKernelNames();
    void stateChanged(OpenMM::State::DataType changed);
    double computeKineticEnergy();
    bool kineticEnergyRequiresForce() const { return false; }
    void createCheckpoint(std::ostream& stream) const;
    void loadCheckpoint(std::istream& stream);
private:
    void requireContext() const;
    OpenMM::Vec3 gravity;
    DampingScheme dampingScheme;
    OpenMM::Kernel kernel;
    bool bound = false;
};

} // namespace OpenMMDem

#endif
