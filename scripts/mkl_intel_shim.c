/* MKL's vendor check, answered "Intel": preloaded (LD_PRELOAD) into a campaign whose commit predates the
 * vendor-neutral numerics profile, so that on an AMD CPU MKL honours MKL_CBWR=AVX2,STRICT as it does on an
 * Intel one and computes the Intel machine's bytes (docs/CAMPAIGNS.md says how that was checked).
 *
 * MKL asks these two functions, exported by torch's libtorch_cpu.so (MKL linked in), which code paths the CPU
 * may take; on other vendors' CPUs it otherwise takes its own dispatch and ignores the CBWR branch. A symbol
 * defined in a preloaded library comes first in the dynamic linker's search, so these answer instead.
 * Built by scripts/campaign.sh:  cc -shared -fPIC -O2 -o SHIM.so scripts/mkl_intel_shim.c
 */
int mkl_serv_intel_cpu_true(void) { return 1; }
int mkl_serv_intel_cpu(void) { return 1; }
