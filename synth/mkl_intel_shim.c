/* MKL's vendor check, answered "Intel" (synth/numerics.py, `mkl_shim`).
 *
 * MKL grants its conditional-reproducibility ISA branches (MKL_CBWR=AVX2,STRICT: one code path, one order of
 * summation) on Intel CPUs only; on other vendors' CPUs it reports MKL_CBWR_COMPATIBLE and picks its kernels by
 * itself, so the same GEMM rounds otherwise there. It asks these two functions, which torch's libtorch_cpu.so
 * (MKL linked in) exports; a library loaded into the global scope before it (ctypes RTLD_GLOBAL in the process
 * itself, LD_PRELOAD in the processes it starts) answers first, and MKL then grants the branch and runs the
 * Intel machine's AVX2 code on any x86-64 CPU with AVX2 and FMA.
 *
 * Built once per source by synth.numerics:  cc -shared -fPIC -O2 -o SHIM.so mkl_intel_shim.c
 */
int mkl_serv_intel_cpu_true(void) { return 1; }
int mkl_serv_intel_cpu(void) { return 1; }
