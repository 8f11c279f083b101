# The openmm-dem C++ plugin: the public API library (with serialization), the Reference platform
# kernels, the SWIG Python module and the C++ tests, all built against an OpenMM installation such as
# the PyPI wheel's OpenMM.libs folder.
cmake_minimum_required(VERSION 3.16)
project(OpenMMDem LANGUAGES CXX)

set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_POSITION_INDEPENDENT_CODE ON)
if(NOT CMAKE_BUILD_TYPE)
    set(CMAKE_BUILD_TYPE Release)
endif()
# No build-environment path may leak into the installed libraries' RUNPATH.
set(CMAKE_INSTALL_RPATH_USE_LINK_PATH OFF)
set(CMAKE_SKIP_BUILD_RPATH OFF)

set(OPENMM_DIR "" CACHE PATH "OpenMM installation (include/ and lib/), e.g. site-packages/OpenMM.libs")
if(NOT EXISTS "${OPENMM_DIR}/include/OpenMM.h")
    message(FATAL_ERROR "OPENMM_DIR='${OPENMM_DIR}' holds no include/OpenMM.h")
endif()
find_library(OPENMM_LIBRARY OpenMM PATHS "${OPENMM_DIR}/lib" NO_DEFAULT_PATH REQUIRED)
option(OPENMMDEM_BUILD_PYTHON "Build the SWIG Python module" ON)
option(OPENMMDEM_BUILD_TESTS "Build the C++ tests" OFF)

include_directories("${OPENMM_DIR}/include" "${OPENMM_DIR}/include/openmm/reference"
                    "${CMAKE_CURRENT_SOURCE_DIR}/openmmapi/include" "${CMAKE_CURRENT_SOURCE_DIR}/serialization/include")

# Public API and serialization proxies.
add_library(OpenMMDem SHARED
    openmmapi/src/DemForce.cpp openmmapi/src/DemForceImpl.cpp openmmapi/src/DemIntegrator.cpp openmmapi/src/NormalLawProgram.cpp
    serialization/src/DemSerializationProxies.cpp)
target_link_libraries(OpenMMDem PRIVATE ${OPENMM_LIBRARY})
set_target_properties(OpenMMDem PROPERTIES INSTALL_RPATH "$ORIGIN:$ORIGIN/../../OpenMM.libs/lib"
                      BUILD_RPATH "${OPENMM_DIR}/lib")

# The double-precision contact engine of the Reference and CPU platforms (engine/: one file per thing it
# owns, see engine/DemEngine.h).  The GPU kernels (platforms/common, opencl, cuda) follow below.
set(DEM_ENGINE_SOURCES
    engine/DemEngine.cpp engine/DemMeshes.cpp engine/DemPairList.cpp engine/DemPairContacts.cpp
    engine/DemWallContacts.cpp engine/DemCheckpoint.cpp engine/DemContactModel.cpp)

# Reference platform kernels, with the engine; they would also serve the CPU platform, which shares its
# PlatformData, but the CPU library below replaces them there.
add_library(OpenMMDemReference SHARED
    ${DEM_ENGINE_SOURCES} platforms/reference/src/ReferenceDemKernels.cpp
    platforms/reference/src/ReferenceDemKernelFactory.cpp)
target_include_directories(OpenMMDemReference PRIVATE platforms/reference/src engine)
target_link_libraries(OpenMMDemReference PRIVATE OpenMMDem ${OPENMM_LIBRARY})
set_target_properties(OpenMMDemReference PROPERTIES INSTALL_RPATH "$ORIGIN/..:$ORIGIN/../../../OpenMM.libs/lib"
                      BUILD_RPATH "${OPENMM_DIR}/lib;${CMAKE_CURRENT_BINARY_DIR}")

# CPU platform kernels: the Reference kernels' engine on the CPU platform's thread pool.  They derive
# from the Reference kernel classes, so this library links the Reference one (found beside it).
find_library(OPENMM_CPU_LIBRARY OpenMMCPU PATHS "${OPENMM_DIR}/lib/plugins" "${OPENMM_DIR}/lib" NO_DEFAULT_PATH REQUIRED)
add_library(OpenMMDemCPU SHARED
    platforms/cpu/src/CpuDemKernels.cpp platforms/cpu/src/CpuDemKernelFactory.cpp)
target_include_directories(OpenMMDemCPU PRIVATE platforms/cpu/src platforms/reference/src engine
                           "${OPENMM_DIR}/include/openmm/cpu")
target_link_libraries(OpenMMDemCPU PRIVATE OpenMMDemReference OpenMMDem ${OPENMM_CPU_LIBRARY} ${OPENMM_LIBRARY})
set_target_properties(OpenMMDemCPU PROPERTIES
    INSTALL_RPATH "$ORIGIN:$ORIGIN/..:$ORIGIN/../../../OpenMM.libs/lib:$ORIGIN/../../../OpenMM.libs/lib/plugins"
    BUILD_RPATH "${OPENMM_DIR}/lib;${OPENMM_DIR}/lib/plugins;${CMAKE_CURRENT_BINARY_DIR}")

# GPU kernels on OpenMM's common compute layer (platforms/common), compiled into one library per GPU
# platform.  The device sources are embedded as strings and compiled at run time by the platform.
set(DEM_KERNEL_FILES "${CMAKE_CURRENT_SOURCE_DIR}/platforms/common/src/kernels/demEngine.cc"
                     "${CMAKE_CURRENT_SOURCE_DIR}/platforms/common/src/kernels/demWalls.cc"
                     "${CMAKE_CURRENT_SOURCE_DIR}/openmmapi/include/openmmdem/internal/laws/ContactLawSource.h")
set_property(DIRECTORY APPEND PROPERTY CMAKE_CONFIGURE_DEPENDS ${DEM_KERNEL_FILES})
file(READ "${CMAKE_CURRENT_SOURCE_DIR}/platforms/common/src/kernels/demEngine.cc" DEM_ENGINE_SOURCE)
file(READ "${CMAKE_CURRENT_SOURCE_DIR}/platforms/common/src/kernels/demWalls.cc" DEM_WALLS_SOURCE)
file(READ "${CMAKE_CURRENT_SOURCE_DIR}/openmmapi/include/openmmdem/internal/laws/ContactLawSource.h" DEM_CONTACT_LAW_SOURCE)
configure_file(platforms/common/src/CommonDemKernelSources.cpp.in "${CMAKE_CURRENT_BINARY_DIR}/CommonDemKernelSources.cpp" @ONLY)
set(DEM_COMMON_SOURCES platforms/common/src/CommonDemKernels.cpp "${CMAKE_CURRENT_BINARY_DIR}/CommonDemKernelSources.cpp")
set(DEM_GPU_RPATH "$ORIGIN:$ORIGIN/..:$ORIGIN/../../../OpenMM.libs/lib:$ORIGIN/../../../OpenMM.libs/lib/plugins")

# OpenCL: always built (the openmm wheel ships the OpenCL platform library and the common headers).
find_library(OPENMM_OPENCL_LIBRARY OpenMMOpenCL PATHS "${OPENMM_DIR}/lib/plugins" "${OPENMM_DIR}/lib" NO_DEFAULT_PATH)
if(OPENMM_OPENCL_LIBRARY)
    add_library(OpenMMDemOpenCL SHARED ${DEM_COMMON_SOURCES} platforms/opencl/src/OpenCLDemKernelFactory.cpp)
    target_include_directories(OpenMMDemOpenCL PRIVATE platforms/common/src engine)
    target_link_libraries(OpenMMDemOpenCL PRIVATE OpenMMDemReference OpenMMDem ${OPENMM_OPENCL_LIBRARY} ${OPENMM_LIBRARY})
    set_target_properties(OpenMMDemOpenCL PROPERTIES INSTALL_RPATH "${DEM_GPU_RPATH}"
        BUILD_RPATH "${OPENMM_DIR}/lib;${OPENMM_DIR}/lib/plugins;${CMAKE_CURRENT_BINARY_DIR}")
    install(TARGETS OpenMMDemOpenCL LIBRARY DESTINATION lib/plugins)
else()
    message(WARNING "no libOpenMMOpenCL in ${OPENMM_DIR}: the OpenCL kernels are not built")
endif()

# CUDA: only on request (OPENMMDEM_CUDA=ON), against an OpenMM CUDA platform library (the openmm-cuda-13
# or openmm-cuda-12 wheel installs it into OpenMM.libs).  No CUDA toolkit is needed to build it: OpenMM's
# CUDA platform compiles the device code at run time (NVRTC).
option(OPENMMDEM_CUDA "Build the CUDA kernels (needs OpenMM's CUDA platform in OPENMM_DIR)" OFF)
if(OPENMMDEM_CUDA)
    find_library(OPENMM_CUDA_LIBRARY OpenMMCUDA PATHS "${OPENMM_DIR}/lib/plugins" "${OPENMM_DIR}/lib" NO_DEFAULT_PATH)
    if(NOT OPENMM_CUDA_LIBRARY OR NOT EXISTS "${OPENMM_DIR}/include/openmm/cuda/CudaPlatform.h")
        message(FATAL_ERROR "OPENMMDEM_CUDA: no OpenMM CUDA platform in ${OPENMM_DIR} (pip install openmm-cuda-13==<openmm's version>)")
    endif()
    add_library(OpenMMDemCUDA SHARED ${DEM_COMMON_SOURCES} platforms/cuda/src/CudaDemKernelFactory.cpp)
    target_include_directories(OpenMMDemCUDA PRIVATE platforms/common/src engine)
    target_link_libraries(OpenMMDemCUDA PRIVATE OpenMMDemReference OpenMMDem ${OPENMM_CUDA_LIBRARY} ${OPENMM_LIBRARY})
    set_target_properties(OpenMMDemCUDA PROPERTIES INSTALL_RPATH "${DEM_GPU_RPATH}"
        BUILD_RPATH "${OPENMM_DIR}/lib;${OPENMM_DIR}/lib/plugins;${CMAKE_CURRENT_BINARY_DIR}")
    install(TARGETS OpenMMDemCUDA LIBRARY DESTINATION lib/plugins)
endif()

install(TARGETS OpenMMDem LIBRARY DESTINATION lib)
install(TARGETS OpenMMDemReference OpenMMDemCPU LIBRARY DESTINATION lib/plugins)

if(OPENMMDEM_BUILD_PYTHON)
    find_package(Python3 REQUIRED COMPONENTS Interpreter Development.Module)
    find_program(SWIG_EXECUTABLE NAMES swig REQUIRED)
    execute_process(COMMAND "${Python3_EXECUTABLE}" -c "import numpy; print(numpy.get_include())"
                    OUTPUT_VARIABLE NUMPY_INCLUDE OUTPUT_STRIP_TRAILING_WHITESPACE RESULT_VARIABLE NUMPY_FOUND)
    if(NOT NUMPY_FOUND EQUAL 0)
        message(FATAL_ERROR "numpy is needed to build the Python module (its headers)")
    endif()
    set(SWIG_INTERFACE "${CMAKE_CURRENT_SOURCE_DIR}/../python/src/openmmdem_plugin.i")
    set(WRAPPER "${CMAKE_CURRENT_BINARY_DIR}/openmmdem_pluginPYTHON_wrap.cxx")
    add_custom_command(
        OUTPUT "${WRAPPER}" "${CMAKE_CURRENT_BINARY_DIR}/plugin.py"
        COMMAND "${SWIG_EXECUTABLE}" -python -c++ -w314,325,453,503 -outdir "${CMAKE_CURRENT_BINARY_DIR}"
                -o "${WRAPPER}" -I"${OPENMM_DIR}/include" -I"${CMAKE_CURRENT_SOURCE_DIR}/openmmapi/include"
                "${SWIG_INTERFACE}"
        DEPENDS "${SWIG_INTERFACE}" openmmapi/include/openmmdem/DemForce.h openmmapi/include/openmmdem/DemIntegrator.h
        COMMENT "SWIG: openmmdem_plugin.i")
    Python3_add_library(_plugin MODULE WITH_SOABI "${WRAPPER}")
    target_include_directories(_plugin PRIVATE "${NUMPY_INCLUDE}")
    target_link_libraries(_plugin PRIVATE OpenMMDem ${OPENMM_LIBRARY})
    set_target_properties(_plugin PROPERTIES INSTALL_RPATH "$ORIGIN/lib:$ORIGIN/../OpenMM.libs/lib")
    install(TARGETS _plugin LIBRARY DESTINATION .)
    install(FILES "${CMAKE_CURRENT_BINARY_DIR}/plugin.py" DESTINATION .)
endif()

if(OPENMMDEM_BUILD_TESTS)
    enable_testing()
    foreach(name TestReferenceDemForce TestReferenceDemIntegrator TestReferenceDemWalls TestDemSerialization)
        add_executable(${name} tests/${name}.cpp)
        target_include_directories(${name} PRIVATE platforms/reference/src engine)
        target_link_libraries(${name} PRIVATE OpenMMDem OpenMMDemReference ${OPENMM_LIBRARY})
        set_target_properties(${name} PROPERTIES BUILD_RPATH "${OPENMM_DIR}/lib;${OPENMM_DIR}/lib/plugins;${CMAKE_CURRENT_BINARY_DIR}")
        add_test(NAME ${name} COMMAND ${name})
    endforeach()
    add_executable(TestCpuDemForce tests/TestCpuDemForce.cpp)
    target_compile_definitions(TestCpuDemForce PRIVATE OPENMM_CPU_PLUGIN="${OPENMM_CPU_LIBRARY}")
    target_link_libraries(TestCpuDemForce PRIVATE OpenMMDem OpenMMDemReference OpenMMDemCPU ${OPENMM_LIBRARY})
    set_target_properties(TestCpuDemForce PROPERTIES BUILD_RPATH "${OPENMM_DIR}/lib;${OPENMM_DIR}/lib/plugins;${CMAKE_CURRENT_BINARY_DIR}")
    add_test(NAME TestCpuDemForce COMMAND TestCpuDemForce)
    # The contact laws compiled as C++ and as OpenCL (skipped, exit code 77, where no OpenCL device is found).
    add_executable(TestContactLawsOpenCL tests/TestContactLawsOpenCL.cpp)
    target_compile_definitions(TestContactLawsOpenCL PRIVATE
        CONTACT_LAW_SOURCE="${CMAKE_CURRENT_SOURCE_DIR}/openmmapi/include/openmmdem/internal/laws/ContactLawSource.h")
    target_link_libraries(TestContactLawsOpenCL PRIVATE ${CMAKE_DL_LIBS})
    add_test(NAME TestContactLawsOpenCL COMMAND TestContactLawsOpenCL)
    set_tests_properties(TestContactLawsOpenCL PROPERTIES SKIP_RETURN_CODE 77)
    # The GPU kernels' device code compiled with nvcc as OpenMM's CUDA platform would (where nvcc exists).
    find_program(NVCC_EXECUTABLE nvcc PATHS /usr/local/cuda/bin)
    if(NVCC_EXECUTABLE)
        add_test(NAME TestCudaKernelsCompile COMMAND "${CMAKE_COMMAND}" -DNVCC=${NVCC_EXECUTABLE}
                 -DPRELUDE=${CMAKE_CURRENT_SOURCE_DIR}/tests/CudaCommonPrelude.h
                 -DLAWS=${CMAKE_CURRENT_SOURCE_DIR}/openmmapi/include/openmmdem/internal/laws/ContactLawSource.h
                 "-DENGINE=${CMAKE_CURRENT_SOURCE_DIR}/platforms/common/src/kernels/demEngine.cc;${CMAKE_CURRENT_SOURCE_DIR}/platforms/common/src/kernels/demWalls.cc"
                 -DOUT=${CMAKE_CURRENT_BINARY_DIR} -P ${CMAKE_CURRENT_SOURCE_DIR}/tests/CheckCudaKernels.cmake)
    endif()
endif()
