/*
 * What OpenMM's CUDA platform defines before the source of a common-compute program, enough to compile
 * the DEM kernels (kernels/demEngine.cc with ContactLawSource.h) with nvcc here, where no GPU runs them:
 * the common framework's macros and the real/mixed types of the precision chosen by DEM_TEST_DOUBLE.
 */
#define KERNEL extern "C" __global__
#define DEVICE __device__
#define LOCAL __shared__
#define LOCAL_ARG
#define GLOBAL
#define RESTRICT __restrict__
#define LOCAL_ID threadIdx.x
#define LOCAL_SIZE blockDim.x
#define GLOBAL_ID (blockIdx.x*blockDim.x+threadIdx.x)
#define GLOBAL_SIZE (blockDim.x*gridDim.x)
#define GROUP_ID blockIdx.x
#define NUM_GROUPS gridDim.x
#define SYNC_THREADS __syncthreads();
#define MEM_FENCE __threadfence_block();
#define ATOMIC_ADD(dest, value) atomicAdd(dest, value)
typedef long long mm_long;
typedef unsigned long long mm_ulong;
#ifdef DEM_TEST_DOUBLE
typedef double real;
typedef double4 real4;
#define make_real4 make_double4
#else
typedef float real;
typedef float4 real4;
#define make_real4 make_float4
#define DEM_MIXED 1
#endif
typedef double mixed;
typedef double3 mixed3;
typedef double4 mixed4;
#define make_mixed3 make_double3
#define make_mixed4 make_double4
/* the program's defines (set by CommonDemEngine::initialize) */
#define NUM_PARTICLES 1000
#define MAX_NEIGHBORS 88
#define NUM_BUCKETS 2048
#define NUM_MATERIALS 2
#define LAW_FIELDS 14
#define SCAN_THREADS 256
#define DEM_PADDED_ATOMS 1024
#define NUM_TRIANGLES 500
#define NUM_MESHES 2
#define NUM_TRIANGLE_BUCKETS 1024
#define MAX_WALL_CANDIDATES 64
#define MAX_WALL_CONTACTS 8
#define MAX_FOUND 16
/* the laws' types, as CommonDemEngine::initialize sets them */
#define DEM_REAL mixed
#define DEM_REAL3 mixed3
#define DEM_MAKE3(x, y, z) make_mixed3(x, y, z)
#define DEM_FN DEVICE static inline
#define DEM_SQRT(x) sqrt(x)
#define DEM_FMAX(a, b) fmax(a, b)
#define DEM_FMIN(a, b) fmin(a, b)
#define DEM_X(v) (v).x
#define DEM_Y(v) (v).y
#define DEM_Z(v) (v).z
