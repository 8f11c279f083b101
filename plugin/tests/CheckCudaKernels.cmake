# Compiles the GPU kernels' device code with nvcc (cmake -P; NVCC, PRELUDE, LAWS, ENGINE, OUT set by the
# caller; ENGINE: the kernel files, a list), in mixed and double precision, as OpenMM's CUDA platform would at run time.
file(READ "${PRELUDE}" prelude)
file(READ "${LAWS}" laws)
set(engine "")
foreach(file ${ENGINE})   # the kernel files, in program order
    file(READ "${file}" text)
    string(APPEND engine "${text}")
endforeach()
foreach(mode mixed double)
    set(define "")
    if(mode STREQUAL "double")
        set(define "#define DEM_TEST_DOUBLE 1\n")
    endif()
    file(WRITE "${OUT}/demEngine_${mode}.cu" "${define}${prelude}${laws}${engine}")
    execute_process(COMMAND "${NVCC}" -c -std=c++17 -arch=sm_90 -o "${OUT}/demEngine_${mode}.o" "${OUT}/demEngine_${mode}.cu"
                    RESULT_VARIABLE result OUTPUT_VARIABLE out ERROR_VARIABLE err)
    if(NOT result EQUAL 0)
        message(FATAL_ERROR "nvcc failed on the ${mode}-precision kernels:\n${out}${err}")
    endif()
    message(STATUS "the ${mode}-precision kernels compile with nvcc")
endforeach()
