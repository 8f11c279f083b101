#ifndef OPENMMDEM_SERIALIZATIONPROXIES_H_
#define OPENMMDEM_SERIALIZATIONPROXIES_H_

#include "openmm/serialization/SerializationProxy.h"

namespace OpenMMDem {

class DemForceProxy : public OpenMM::SerializationProxy {
public:
    DemForceProxy() : OpenMM::SerializationProxy("DemForce") {}
    void serialize(const void* object, OpenMM::SerializationNode& node) const;
    void* deserialize(const OpenMM::SerializationNode& node) const;
};

class DemIntegratorProxy : public OpenMM::SerializationProxy {
public:
    DemIntegratorProxy() : OpenMM::SerializationProxy("DemIntegrator") {}
    void serialize(const void* object, OpenMM::SerializationNode& node) const;
    void* deserialize(const OpenMM::SerializationNode& node) const;
};

} // namespace OpenMMDem

#endif
