#ifndef OPENMMDEM_COMMONDEMKERNELSOURCES_H_
#define OPENMMDEM_COMMONDEMKERNELSOURCES_H_

// The device sources, embedded at build time (CommonDemKernelSources.cpp.in, filled in by CMake) and
// compiled at run time by ComputeContext::compileProgram for the platform in use.
#include <string>

namespace OpenMMDem {
namespace CommonDemKernelSources {
extern const std::string contactLawSource;   // openmmapi/include/openmmdem/internal/laws/ContactLawSource.h
extern const std::string demEngine;          // kernels/demEngine.cc
extern const std::string demWalls;           // kernels/demWalls.cc
}
}

#endif
