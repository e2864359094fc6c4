#include "mvgsr/core/parallel.h"

#include <omp.h>

namespace mvgsr {
int hardware_threads() {
  return omp_get_num_procs() > 0 ? omp_get_num_procs() : 1;
}
int default_threads() {
  // omp_get_max_threads() is the nthreads ICV: OMP_NUM_THREADS (its first value) or the
  // implementation's default, all available processors.
  return omp_get_max_threads() > 0 ? omp_get_max_threads() : 1;
}
}  // namespace mvgsr
