// The contact laws are one source for every platform: laws/ContactLawSource.h compiled as C++ (as the
// CPU engine does) and as an OpenCL kernel (as the GPU kernels will) must give the same numbers.
//
// OpenCL is reached through the ICD loader (libOpenCL.so.1, opened at run time) with the few entry
// points declared here, so the test needs no OpenCL headers.  Without an OpenCL platform offering double
// precision it reports itself skipped (exit code 77); CI installs PoCL, which provides one on the CPU.
#include "openmmdem/internal/ContactLaws.h"
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <dlfcn.h>
#include <fstream>
#include <iostream>
#include <sstream>
#include <string>
#include <vector>

using namespace OpenMMDem::ContactLaws;
using OpenMM::Vec3;

namespace {

// ---- the OpenCL 1.2 C API entry points used here (types as in the Khronos headers)
typedef int32_t cl_int;
typedef uint32_t cl_uint;
typedef uint64_t cl_ulong;
typedef uint64_t cl_bitfield;
typedef void* cl_platform_id;
typedef void* cl_device_id;
typedef void* cl_context;
typedef void* cl_command_queue;
typedef void* cl_program;
typedef void* cl_kernel;
typedef void* cl_mem;
const cl_bitfield CL_DEVICE_TYPE_ALL = 0xFFFFFFFF;
const cl_uint CL_DEVICE_DOUBLE_FP_CONFIG = 0x1032;
const cl_uint CL_DEVICE_NAME = 0x102B;
const cl_uint CL_PROGRAM_BUILD_LOG = 0x1183;
const cl_bitfield CL_MEM_READ_WRITE = 1 << 0;
const cl_bitfield CL_MEM_COPY_HOST_PTR = 1 << 5;

struct OpenCL {
    cl_int (*getPlatformIDs)(cl_uint, cl_platform_id*, cl_uint*);
    cl_int (*getDeviceIDs)(cl_platform_id, cl_bitfield, cl_uint, cl_device_id*, cl_uint*);
    cl_int (*getDeviceInfo)(cl_device_id, cl_uint, size_t, void*, size_t*);
    cl_context (*createContext)(const intptr_t*, cl_uint, const cl_device_id*, void*, void*, cl_int*);
    cl_command_queue (*createCommandQueue)(cl_context, cl_device_id, cl_bitfield, cl_int*);
    cl_program (*createProgramWithSource)(cl_context, cl_uint, const char**, const size_t*, cl_int*);
    cl_int (*buildProgram)(cl_program, cl_uint, const cl_device_id*, const char*, void*, void*);
    cl_int (*getProgramBuildInfo)(cl_program, cl_device_id, cl_uint, size_t, void*, size_t*);
    cl_kernel (*createKernel)(cl_program, const char*, cl_int*);
    cl_mem (*createBuffer)(cl_context, cl_bitfield, size_t, void*, cl_int*);
    cl_int (*setKernelArg)(cl_kernel, cl_uint, size_t, const void*);
    cl_int (*enqueueNDRangeKernel)(cl_command_queue, cl_kernel, cl_uint, const size_t*, const size_t*, const size_t*,
                                   cl_uint, const void*, void*);
    cl_int (*enqueueReadBuffer)(cl_command_queue, cl_mem, cl_uint, size_t, size_t, void*, cl_uint, const void*, void*);
    cl_int (*finish)(cl_command_queue);
};

template <class F> bool load(void* lib, const char* name, F& f) {
    f = (F) dlsym(lib, name);
    return f != nullptr;
}

bool loadOpenCL(OpenCL& cl) {
    void* lib = dlopen("libOpenCL.so.1", RTLD_NOW);
    if (lib == nullptr)
        lib = dlopen("libOpenCL.so", RTLD_NOW);
    if (lib == nullptr)
        return false;
    return load(lib, "clGetPlatformIDs", cl.getPlatformIDs) && load(lib, "clGetDeviceIDs", cl.getDeviceIDs) &&
           load(lib, "clGetDeviceInfo", cl.getDeviceInfo) && load(lib, "clCreateContext", cl.createContext) &&
           load(lib, "clCreateCommandQueue", cl.createCommandQueue) &&
           load(lib, "clCreateProgramWithSource", cl.createProgramWithSource) &&
           load(lib, "clBuildProgram", cl.buildProgram) && load(lib, "clGetProgramBuildInfo", cl.getProgramBuildInfo) &&
           load(lib, "clCreateKernel", cl.createKernel) && load(lib, "clCreateBuffer", cl.createBuffer) &&
           load(lib, "clSetKernelArg", cl.setKernelArg) && load(lib, "clEnqueueNDRangeKernel", cl.enqueueNDRangeKernel) &&
           load(lib, "clEnqueueReadBuffer", cl.enqueueReadBuffer) && load(lib, "clFinish", cl.finish);
}

// ---- the contacts, packed as flat arrays so that one kernel argument carries them
const int OutputsPerCase = 18;  // 5 ints and 34 doubles in per case (see pack)

struct Case {
    DemContactParameters p;
    DemContactInput in;
    Vec3 xi;
    double historyDt, guardDt;
};

void pack(const Case& c, std::vector<int>& ints, std::vector<double>& d) {
    ints.insert(ints.end(), {c.p.normalLaw, c.p.dampingLaw, c.p.tangentialLaw, c.p.rollingLaw, c.p.includeNormalSpring});
    auto v = [&](const Vec3& x) { d.insert(d.end(), {x[0], x[1], x[2]}); };
    d.insert(d.end(), {c.p.stiffness, c.p.tangentialStiffness, c.p.tangentialDampingRatio, c.p.youngsModulus,
                       c.p.shearModulus, c.p.zeta, c.p.friction, c.p.rollingFriction});
    v(c.in.normal);
    d.insert(d.end(), {c.in.overlap, c.in.armI, c.in.armJ, c.in.effectiveMass, c.in.effectiveRadius,
                       c.in.circleDistance, c.in.radiusI, c.in.radiusJ});
    v(c.in.historyVelocity);
    v(c.in.dampingVelocity);
    v(c.in.relativeSpin);
    d.push_back(c.in.rollingInverseInertia);
    v(c.xi);
    d.insert(d.end(), {c.historyDt, c.guardDt});
}

std::vector<double> evaluateInCpp(Case c) {
    DemContactOutput r = demEvaluateContact(&c.p, &c.in, &c.xi, c.historyDt, c.guardDt);
    std::vector<double> out;
    for (const Vec3& x : {r.forceOnI, r.torqueOnI, r.torqueOnJ})
        out.insert(out.end(), {x[0], x[1], x[2]});
    out.insert(out.end(), {r.normalForce, r.energy, r.normalDamping, r.tangentialDamping, r.sliding,
                           r.rolling, c.xi[0], c.xi[1], c.xi[2]});
    return out;
}

// The kernel unpacks a case in the order of pack() and writes the outputs in the order of evaluateInCpp().
const char* KernelSource = R"CL(
__kernel void evaluate(__global const int* ints, __global const double* d, __global double* out, int count) {
    int c = get_global_id(0);
    if (c >= count)
        return;
    __global const int* q = ints + 5 * c;
    __global const double* x = d + 34 * c;
    DemContactParameters p;
    p.normalLaw = q[0]; p.dampingLaw = q[1]; p.tangentialLaw = q[2]; p.rollingLaw = q[3]; p.includeNormalSpring = q[4];
    p.stiffness = x[0]; p.tangentialStiffness = x[1]; p.tangentialDampingRatio = x[2]; p.youngsModulus = x[3];
    p.shearModulus = x[4]; p.zeta = x[5]; p.friction = x[6]; p.rollingFriction = x[7];
    DemContactInput in;
    in.normal = make_real3(x[8], x[9], x[10]);
    in.overlap = x[11]; in.armI = x[12]; in.armJ = x[13]; in.effectiveMass = x[14]; in.effectiveRadius = x[15];
    in.circleDistance = x[16]; in.radiusI = x[17]; in.radiusJ = x[18];
    in.historyVelocity = make_real3(x[19], x[20], x[21]);
    in.dampingVelocity = make_real3(x[22], x[23], x[24]);
    in.relativeSpin = make_real3(x[25], x[26], x[27]);
    in.rollingInverseInertia = x[28];
    real3 xi = make_real3(x[29], x[30], x[31]);
    DemContactOutput r = demEvaluateContact(&p, &in, &xi, x[32], x[33]);
    __global double* o = out + 18 * c;
    o[0] = r.forceOnI.x; o[1] = r.forceOnI.y; o[2] = r.forceOnI.z;
    o[3] = r.torqueOnI.x; o[4] = r.torqueOnI.y; o[5] = r.torqueOnI.z;
    o[6] = r.torqueOnJ.x; o[7] = r.torqueOnJ.y; o[8] = r.torqueOnJ.z;
    o[9] = r.normalForce; o[10] = r.energy; o[11] = r.normalDamping; o[12] = r.tangentialDamping;
    o[13] = r.sliding; o[14] = r.rolling; o[15] = xi.x; o[16] = xi.y; o[17] = xi.z;
}
)CL";

// What OpenMM's compute framework defines before common kernel code, for plain OpenCL in double
// precision; contraction into fused multiply-adds is off, as the C++ build has none.
const char* Prelude = R"CL(
#pragma OPENCL EXTENSION cl_khr_fp64 : enable
#pragma OPENCL FP_CONTRACT OFF
#define real double
#define real3 double3
#define make_real3(x, y, z) ((double3) ((x), (y), (z)))
#define DEVICE
)CL";

std::vector<Case> makeCases() {
    std::vector<Case> cases;
    const int laws[][4] = {{DEM_NORMAL_LINEAR, DEM_DAMPING_EQ12, DEM_TANGENTIAL_LINEAR, DEM_ROLLING_CONTACT_CIRCLE},
                           {DEM_NORMAL_HERTZ, DEM_DAMPING_HERTZ_MINDLIN, DEM_TANGENTIAL_MINDLIN, DEM_ROLLING_CONTACT_CIRCLE},
                           {DEM_NORMAL_HERTZ, DEM_DAMPING_HERTZ_MINDLIN, DEM_TANGENTIAL_MINDLIN, DEM_ROLLING_FIXED_ARM},
                           {DEM_NORMAL_LINEAR, DEM_DAMPING_EQ12, DEM_TANGENTIAL_LINEAR, DEM_ROLLING_FIXED_ARM}};
    for (int model = 0; model < 4; model++)
        for (int variant = 0; variant < 6; variant++) {
            Case c;
            c.p.normalLaw = laws[model][0];
            c.p.dampingLaw = laws[model][1];
            c.p.tangentialLaw = laws[model][2];
            c.p.rollingLaw = laws[model][3];
            c.p.includeNormalSpring = variant != 5;
            c.p.customLaw = nullptr;
            c.p.stiffness = 6.02e6;
            c.p.tangentialStiffness = 2.0 / 7.0 * c.p.stiffness;
            c.p.tangentialDampingRatio = 0.3 * variant;
            c.p.youngsModulus = 6.0 + variant;
            c.p.shearModulus = 2.3 + 0.1 * variant;
            c.p.zeta = dampingRatio(0.1 + 0.15 * variant);
            c.p.friction = variant == 1 ? 0.0 : 0.3 + 0.5 * (variant == 3);  // variant 3 sticks harder
            c.p.rollingFriction = variant % 2 == 0 ? 0.1 : 0.0;
            bool wall = variant == 4;
            double ri = 1e6, rj = wall ? -1.0 : 0.8e6, delta = 1e3 * (1 + variant);
            double d = wall ? ri - delta : ri + rj - delta;
            c.in.normal = Vec3(0.6, 0.0, 0.8);
            c.in.overlap = delta;
            c.in.armI = wall ? d : contactPlaneDistance(d, ri, rj);
            c.in.armJ = wall ? 0.0 : d - c.in.armI;
            c.in.effectiveMass = wall ? 4.4e15 : 1.5e15;
            c.in.effectiveRadius = wall ? ri : ri * rj / (ri + rj);
            c.in.circleDistance = d;
            c.in.radiusI = ri;
            c.in.radiusJ = rj;
            c.in.historyVelocity = Vec3(-0.2e-3 * variant, 0.1e-3, -0.3e-3);
            c.in.dampingVelocity = c.in.historyVelocity + Vec3(1e-6, -2e-6, 3e-6);
            c.in.relativeSpin = Vec3(3e-9, -1e-9 * variant, 2e-9);
            c.in.rollingInverseInertia = 1.0 / (0.4 * 1.5e15 * 1e12);
            c.xi = Vec3(10.0 * variant, -5.0, 7.5 * variant);
            c.historyDt = variant == 2 ? 0.0 : 5.41e6;
            c.guardDt = 5.41e6;
            cases.push_back(c);
        }
    return cases;
}

std::string readFile(const std::string& path) {
    std::ifstream f(path);
    if (!f)
        throw std::runtime_error("cannot read " + path);
    std::stringstream s;
    s << f.rdbuf();
    return s.str();
}

#define CHECK(call)                                                                       \
    {                                                                                     \
        cl_int err_ = (call);                                                             \
        if (err_ != 0)                                                                    \
            throw std::runtime_error(std::string(#call) + " failed: " + std::to_string(err_)); \
    }

} // namespace

int main() {
    try {
        OpenCL cl;
        if (!loadOpenCL(cl)) {
            std::cout << "TestContactLawsOpenCL: skipped (no OpenCL ICD loader)" << std::endl;
            return 77;
        }
        cl_uint numPlatforms = 0;
        cl_platform_id platforms[8];
        if (cl.getPlatformIDs(8, platforms, &numPlatforms) != 0 || numPlatforms == 0) {
            std::cout << "TestContactLawsOpenCL: skipped (no OpenCL platform)" << std::endl;
            return 77;
        }
        cl_device_id device = nullptr;
        for (cl_uint k = 0; k < std::min<cl_uint>(numPlatforms, 8) && device == nullptr; k++) {
            cl_device_id devices[8];
            cl_uint numDevices = 0;
            if (cl.getDeviceIDs(platforms[k], CL_DEVICE_TYPE_ALL, 8, devices, &numDevices) != 0)
                continue;
            for (cl_uint m = 0; m < std::min<cl_uint>(numDevices, 8) && device == nullptr; m++) {
                cl_ulong fp64 = 0;
                if (cl.getDeviceInfo(devices[m], CL_DEVICE_DOUBLE_FP_CONFIG, sizeof(fp64), &fp64, nullptr) == 0 && fp64 != 0)
                    device = devices[m];
            }
        }
        if (device == nullptr) {
            std::cout << "TestContactLawsOpenCL: skipped (no OpenCL device with double precision)" << std::endl;
            return 77;
        }
        char name[256] = {0};
        cl.getDeviceInfo(device, CL_DEVICE_NAME, sizeof(name) - 1, name, nullptr);

        std::string source = std::string(Prelude) + readFile(CONTACT_LAW_SOURCE) + KernelSource;
        cl_int err;
        cl_context context = cl.createContext(nullptr, 1, &device, nullptr, nullptr, &err);
        CHECK(err);
        cl_command_queue queue = cl.createCommandQueue(context, device, 0, &err);
        CHECK(err);
        const char* text = source.c_str();
        size_t length = source.size();
        cl_program program = cl.createProgramWithSource(context, 1, &text, &length, &err);
        CHECK(err);
        if (cl.buildProgram(program, 1, &device, "-cl-std=CL1.2", nullptr, nullptr) != 0) {
            std::vector<char> log(1 << 16, 0);
            cl.getProgramBuildInfo(program, device, CL_PROGRAM_BUILD_LOG, log.size() - 1, log.data(), nullptr);
            throw std::runtime_error(std::string("the contact laws do not compile as OpenCL:\n") + log.data());
        }
        cl_kernel kernel = cl.createKernel(program, "evaluate", &err);
        CHECK(err);

        std::vector<Case> cases = makeCases();
        std::vector<int> ints;
        std::vector<double> doubles;
        for (const Case& c : cases)
            pack(c, ints, doubles);
        int count = (int) cases.size();
        std::vector<double> out(OutputsPerCase * cases.size(), 0.0);
        cl_mem intBuffer = cl.createBuffer(context, CL_MEM_READ_WRITE | CL_MEM_COPY_HOST_PTR, ints.size() * sizeof(int), ints.data(), &err);
        CHECK(err);
        cl_mem doubleBuffer = cl.createBuffer(context, CL_MEM_READ_WRITE | CL_MEM_COPY_HOST_PTR, doubles.size() * sizeof(double), doubles.data(), &err);
        CHECK(err);
        cl_mem outBuffer = cl.createBuffer(context, CL_MEM_READ_WRITE, out.size() * sizeof(double), nullptr, &err);
        CHECK(err);
        CHECK(cl.setKernelArg(kernel, 0, sizeof(cl_mem), &intBuffer));
        CHECK(cl.setKernelArg(kernel, 1, sizeof(cl_mem), &doubleBuffer));
        CHECK(cl.setKernelArg(kernel, 2, sizeof(cl_mem), &outBuffer));
        CHECK(cl.setKernelArg(kernel, 3, sizeof(int), &count));
        size_t global = cases.size();
        CHECK(cl.enqueueNDRangeKernel(queue, kernel, 1, nullptr, &global, nullptr, 0, nullptr, nullptr));
        CHECK(cl.enqueueReadBuffer(queue, outBuffer, 1, 0, out.size() * sizeof(double), out.data(), 0, nullptr, nullptr));
        CHECK(cl.finish(queue));

        // Compare, each output relative to the largest magnitude of its kind over the cases.
        double worst = 0.0;
        int identical = 0, total = 0, nonzero = 0;
        for (size_t c = 0; c < cases.size(); c++) {
            std::vector<double> expected = evaluateInCpp(cases[c]);
            for (int k = 0; k < OutputsPerCase; k++) {
                double e = expected[k], f = out[OutputsPerCase * c + k];
                double scale = std::max(std::fabs(e), 1e-300);
                double rel = e == f ? 0.0 : std::fabs(e - f) / scale;
                if (!std::isfinite(f) || !std::isfinite(e))
                    throw std::runtime_error("non-finite output in case " + std::to_string(c));
                worst = std::max(worst, rel);
                identical += e == f;
                nonzero += e != 0.0;
                total++;
            }
        }
        std::printf("TestContactLawsOpenCL: %d contacts on '%s': %d of %d outputs identical (%d non-zero), "
                    "largest relative difference %.3g\n", count, name, identical, total, nonzero, worst);
        if (nonzero < total / 2)
            throw std::runtime_error("the cases exercise too little of the laws");
        if (worst > 1e-14)
            throw std::runtime_error("OpenCL and C++ disagree by more than 1e-14 relative");
    }
    catch (const std::exception& e) {
        std::cout << "TestContactLawsOpenCL FAILED: " << e.what() << std::endl;
        return 1;
    }
    std::cout << "TestContactLawsOpenCL: Done" << std::endl;
    return 0;
}
