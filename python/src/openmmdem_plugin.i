/* SWIG interface of the openmm-dem C++ plugin.  Only the public classes are wrapped; methods that take
   or return Vec3 lists use flat lists of doubles here and get their numpy shape in openmmdem/_api.py. */
%module(package="openmmdem") plugin

%import(module="openmm") "swig/OpenMMSwigHeaders.i"
%include "swig/typemaps.i"
%include "std_string.i"

%{
#define NPY_NO_DEPRECATED_API NPY_1_7_API_VERSION
#include <numpy/arrayobject.h>
#include "openmmdem/DemForce.h"
#include "openmmdem/DemIntegrator.h"
#include "OpenMM.h"
#include "OpenMMAmoeba.h"
#include "OpenMMDrude.h"
#include "openmm/RPMDIntegrator.h"
#include "openmm/RPMDMonteCarloBarostat.h"
#include <vector>

// OpenMM's typemaps name Vec3 unqualified and call isNumpyAvailable(), which a plugin must provide.
using OpenMM::Vec3;
int isNumpyAvailable() {
    static bool initialized = false, available = false;
    if (!initialized) {
        initialized = true;
        available = (_import_array() >= 0);
        if (!available)
            PyErr_Clear();
    }
    return available;
}

static PyObject* flatList(const std::vector<OpenMM::Vec3>& v) {
    PyObject* list = PyList_New(3 * v.size());
    for (size_t i = 0; i < v.size(); i++)
        for (int d = 0; d < 3; d++)
            PyList_SET_ITEM(list, 3 * i + d, PyFloat_FromDouble(v[i][d]));
    return list;
}
static std::vector<OpenMM::Vec3> vec3s(const std::vector<double>& flat) {
    if (flat.size() % 3 != 0)
        throw OpenMM::OpenMMException("expected a flat list of 3-vectors (length a multiple of 3)");
    std::vector<OpenMM::Vec3> v(flat.size() / 3);
    for (size_t i = 0; i < v.size(); i++)
        v[i] = OpenMM::Vec3(flat[3 * i], flat[3 * i + 1], flat[3 * i + 2]);
    return v;
}
%}

/* C++ exceptions become openmm.OpenMMException, as for OpenMM's own classes. */
%exception {
    try {
        $action
    }
    catch (std::exception& e) {
        PyObject* module = PyImport_ImportModule("openmm");
        PyObject* type = module != NULL ? PyObject_GetAttrString(module, "OpenMMException") : NULL;
        PyErr_Clear();
        PyErr_SetString(type != NULL ? type : PyExc_Exception, e.what());
        Py_XDECREF(type);
        Py_XDECREF(module);
        SWIG_fail;
    }
}

namespace OpenMMDem {

struct DemContactStatistics {
    int pairContacts, wallFaceContacts, wallEdgeContacts, wallVertexContacts;
    long long duplicateWallContactsRemoved;
    long long neighborListBuilds;
    double maxOverlap;
    long long tangentialHistorySlots;
    double dissipatedNormalDamping, dissipatedTangentialDamping, dissipatedSliding, dissipatedRolling;
    int liquidBridges;
    double dissipatedCapillary, dissipatedBridgeViscous;
    long long deviceSteps, deviceLaunches, deviceClears, deviceUploads, deviceDownloads;
};

class DemForce : public OpenMM::Force {
public:
    enum RollingModel { RollingContactCircle = 0, RollingFixedArm = 1 };
    enum ContactModel { ContactLinear = 0, ContactHertzMindlin = 1 };
    ContactModel getContactModel() const;
    void setContactModel(ContactModel model);
    const std::string& getNormalLaw() const;
    void setNormalLaw(const std::string& expression);
    void setMaterialElasticity(int index, double youngsModulus, double poissonRatio);
    bool getMaterialHasElasticity(int index) const;
    DemForce(double stiffness = 6.02214076e6);
    double getStiffness() const;
    void setStiffness(double k);
    double getTangentialStiffness() const;
    void setTangentialStiffness(double kt);
    double getTangentialDampingRatio() const;
    void setTangentialDampingRatio(double ratio);
    RollingModel getRollingModel() const;
    void setRollingModel(RollingModel model);
    bool getIncludeNormalSpring() const;
    void setIncludeNormalSpring(bool include);
    double getNeighborListFactor() const;
    void setNeighborListFactor(double kab);
    bool getWallVelocityAtContactPoint() const;
    void setWallVelocityAtContactPoint(bool atContact);
    int addMaterial(double restitution, double friction, double rollingFriction);
    int getNumMaterials() const;
    void setMaterialParameters(int index, double restitution, double friction, double rollingFriction);
    void setPairParameters(int material1, int material2, double restitution, double friction, double rollingFriction);
    int getNumPairOverrides() const;
    void setMaterialLiquidBridge(int index, double volume, double surfaceTension, double contactAngle, double viscosity = 0.0);
    void setPairLiquidBridge(int material1, int material2, double volume, double surfaceTension, double contactAngle, double viscosity = 0.0);
    int getNumPairLiquidBridges() const;
    int addParticle(double radius, int material);
    int getNumParticles() const;
    void setParticleParameters(int index, double radius, int material);
    int getNumMeshes() const;
    bool getMeshIsRotating(int index) const;
    static std::string getMeshRpmParameterName(int index);
    DemContactStatistics getContactStatistics(OpenMM::Context& context) const;
    void resetMeshLoadSums(OpenMM::Context& context) const;
    void updateParametersInContext(OpenMM::Context& context);
    bool usesPeriodicBoundaryConditions() const;
    %extend {
        /** The DemForce behind a generic Force (as System.getForce and XmlSerializer return it), as
            OpenMM's plugins do it; an error for any other Force.  The System keeps ownership. */
        static OpenMMDem::DemForce& cast(OpenMM::Force& force) {
            OpenMMDem::DemForce* dem = dynamic_cast<OpenMMDem::DemForce*>(&force);
            if (dem == NULL)
                throw OpenMM::OpenMMException("DemForce.cast: this Force is not a DemForce");
            return *dem;
        }
        /** Whether a generic Force is a DemForce. */
        static bool isinstance(OpenMM::Force& force) {
            return dynamic_cast<OpenMMDem::DemForce*>(&force) != NULL;
        }
        PyObject* getMaterialParameters(int index) const {
            double e, mu, muR;
            self->getMaterialParameters(index, e, mu, muR);
            return Py_BuildValue("(ddd)", e, mu, muR);
        }
        PyObject* getMaterialElasticity(int index) const {
            double E, nu;
            self->getMaterialElasticity(index, E, nu);
            return Py_BuildValue("(dd)", E, nu);
        }
        PyObject* getMaterialLiquidBridge(int index) const {
            double v, g, t, mu;
            bool has = self->getMaterialLiquidBridge(index, v, g, t, mu);
            return Py_BuildValue("(Odddd)", has ? Py_True : Py_False, v, g, t, mu);
        }
        PyObject* getPairLiquidBridge(int material1, int material2) const {
            double v, g, t, mu;
            bool has = self->getPairLiquidBridge(material1, material2, v, g, t, mu);
            return Py_BuildValue("(Odddd)", has ? Py_True : Py_False, v, g, t, mu);
        }
        PyObject* getPairParameters(int material1, int material2) const {
            double e, mu, muR;
            self->getPairParameters(material1, material2, e, mu, muR);
            return Py_BuildValue("(ddd)", e, mu, muR);
        }
        PyObject* getParticleParameters(int index) const {
            double r;
            int m;
            self->getParticleParameters(index, r, m);
            return Py_BuildValue("(di)", r, m);
        }
        /** vertices: flat list of 3*V coordinates in nm; triangles: flat list of 3*T vertex indices. */
        int addMeshFlat(const std::vector<double>& vertices, const std::vector<double>& triangles, int material, double stiffness) {
            std::vector<int> t(triangles.size());
            for (size_t i = 0; i < t.size(); i++) {
                if (triangles[i] != (double) (int) triangles[i])
                    throw OpenMM::OpenMMException("triangle vertex indices must be integers");
                t[i] = (int) triangles[i];
            }
            return self->addMesh(vec3s(vertices), t, material, stiffness);
        }
        PyObject* getMeshFlat(int index) const {
            std::vector<OpenMM::Vec3> v;
            std::vector<int> t;
            int material;
            double k;
            self->getMeshParameters(index, v, t, material, k);
            PyObject* tri = PyList_New(t.size());
            for (size_t i = 0; i < t.size(); i++)
                PyList_SET_ITEM(tri, i, PyLong_FromLong(t[i]));
            return Py_BuildValue("(NNid)", flatList(v), tri, material, k);
        }
        void setMeshRotationXYZ(int index, double ox, double oy, double oz, double ax, double ay, double az, double rpm) {
            self->setMeshRotation(index, OpenMM::Vec3(ox, oy, oz), OpenMM::Vec3(ax, ay, az), rpm);
        }
        PyObject* getMeshRotationFlat(int index) const {
            OpenMM::Vec3 o, a;
            double rpm;
            self->getMeshRotation(index, o, a, rpm);
            return Py_BuildValue("(ddddddd)", o[0], o[1], o[2], a[0], a[1], a[2], rpm);
        }
        /** Forces in kJ/mol/nm of this DemForce in the current state, flat (see DemForce::getContactForces). */
        PyObject* getContactForcesFlat(OpenMM::Context& context) const {
            return flatList(self->getContactForces(context));
        }
        /** Torques in kJ/mol of the last evaluation, flat. */
        PyObject* getTorquesFlat(OpenMM::Context& context) const {
            return flatList(self->getTorques(context));
        }
        /** (forces kJ/mol/nm, torques kJ/mol) on the meshes in the last evaluation, each flat. */
        PyObject* getMeshLoadsFlat(OpenMM::Context& context) const {
            std::vector<OpenMM::Vec3> f, t;
            self->getMeshLoads(context, f, t);
            return Py_BuildValue("(NN)", flatList(f), flatList(t));
        }
        /** (force sums, torque sums, steps) since the last reset, the sums flat. */
        PyObject* getMeshLoadSumsFlat(OpenMM::Context& context) const {
            std::vector<OpenMM::Vec3> f, t;
            long long steps = self->getMeshLoadSums(context, f, t);
            return Py_BuildValue("(NNL)", flatList(f), flatList(t), steps);
        }
    }
};

class DemIntegrator : public OpenMM::Integrator {
public:
    enum DampingScheme { DampingHalfStep = 0, DampingPredicted = 1 };
    DemIntegrator(double stepSize);
    DampingScheme getDampingScheme() const;
    void setDampingScheme(DampingScheme scheme);
    void step(int steps);
    double getMeshAngle(int mesh) const;
    void setMeshAngle(int mesh, double angle);
    double computeRotationalKineticEnergy();
    %extend {
        DemIntegrator(double stepSize, double gx, double gy, double gz) {
            return new OpenMMDem::DemIntegrator(stepSize, OpenMM::Vec3(gx, gy, gz));
        }
        PyObject* getGravityFlat() const {
            OpenMM::Vec3 g = self->getGravity();
            return Py_BuildValue("(ddd)", g[0], g[1], g[2]);
        }
        void setGravityXYZ(double gx, double gy, double gz) {
            self->setGravity(OpenMM::Vec3(gx, gy, gz));
        }
        /** Angular velocities in rad/ps, flat. */
        PyObject* getAngularVelocitiesFlat() const {
            return flatList(self->getAngularVelocities());
        }
        void setAngularVelocitiesFlat(const std::vector<double>& omega) {
            self->setAngularVelocities(vec3s(omega));
        }
    }
};

}
