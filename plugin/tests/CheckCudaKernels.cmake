# Compiles the GPU kernels' device code with nvcc (cmake -P; NVCC, PRELUDE, LAWS, ENGINE, OUT set by the
# caller; ENGINE: the kernel files, a list), in mixed and double precision, as OpenMM's CUDA platform would at run time,
# and with the code around a user's normal law.
file(READ "${PRELUDE}" prelude)
file(READ "${LAWS}" laws)
set(engine "")
foreach(file ${ENGINE})   # the kernel files, in program order
    file(READ "${file}" text)
    string(APPEND engine "${text}")
endforeach()
# "custom": mixed precision with a user's normal law, whose statements OpenMM's ExpressionUtilities write at
# run time; here a stand-in statement, so that the code around them compiles too.
foreach(mode mixed double custom)
    set(define "")
    if(mode STREQUAL "double")
        set(define "#define DEM_TEST_DOUBLE 1\n")
    elseif(mode STREQUAL "custom")
        set(define "#define DEM_CUSTOM_NORMAL_LAW 1\n#define DEM_CUSTOM_NORMAL_LAW_CODE double demLawTemp0 = lawDelta * lawYoungs; lawForce = demLawTemp0;\n")
    endif()
    file(WRITE "${OUT}/demEngine_${mode}.cu" "${define}${prelude}${laws}${engine}")
    execute_process(COMMAND "${NVCC}" -c -std=c++17 -arch=sm_90 -o "${OUT}/demEngine_${mode}.o" "${OUT}/demEngine_${mode}.cu"
                    RESULT_VARIABLE result OUTPUT_VARIABLE out ERROR_VARIABLE err)
    if(NOT result EQUAL 0)
        message(FATAL_ERROR "nvcc failed on the ${mode}-precision kernels:\n${out}${err}")
    endif()
    message(STATUS "the ${mode} kernels compile with nvcc (mixed, double: the precisions; custom: a user's normal law)")
endforeach()
