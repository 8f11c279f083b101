#ifndef OPENMMDEM_TESTSUPPORT_H_
#define OPENMMDEM_TESTSUPPORT_H_

// Shared scaffolding of the C++ tests: kernel registration and a tiny assertion helper.
#include "openmm/OpenMMException.h"
#include "openmm/Platform.h"
#include <cmath>
#include <iostream>
#include <sstream>
#include <string>

extern "C" void registerDemReferenceKernelFactories();

#define DEM_ASSERT_NEAR(expected, found, tol)                                                              \
    {                                                                                                     \
        double e_ = (expected), f_ = (found);                                                             \
        if (!(std::fabs(e_ - f_) <= (tol) * std::max(1.0, std::fabs(e_)))) {                              \
            std::stringstream s_;                                                                          \
            s_.precision(15);                                                                              \
            s_ << __FILE__ << ":" << __LINE__ << ": expected " << e_ << ", found " << f_;               \
            throw OpenMM::OpenMMException(s_.str());                                                       \
        }                                                                                                 \
    }

#define DEM_ASSERT(cond)                                                                                  \
    {                                                                                                     \
        if (!(cond))                                                                                      \
            throw OpenMM::OpenMMException(std::string(__FILE__) + ":" + std::to_string(__LINE__) + ": " #cond); \
    }

template <class F> int runTests(const char* name, F tests) {
    try {
        registerDemReferenceKernelFactories();
        tests();
    }
    catch (const std::exception& e) {
        std::cout << name << " FAILED: " << e.what() << std::endl;
        return 1;
    }
    std::cout << name << ": Done" << std::endl;
    return 0;
}

#endif
