#include "mvgsr/core/parallel.h"

#include <omp.h>

namespace mvgsr {
int hardware_threads() {
  return omp_get_num_procs() > 0 ? omp_get_num_procs() : 1;
}
}  // namespace mvgsr
