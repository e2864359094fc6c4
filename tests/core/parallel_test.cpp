#include "mvgsr/core/parallel.h"

#include <doctest/doctest.h>
#include <omp.h>

#include <atomic>

using namespace mvgsr;

// A thread option of 0 follows OpenMP's default team size, which OMP_NUM_THREADS sets at start-up
// and omp_set_num_threads changes (the same ICV), so `OMP_NUM_THREADS=1 mvgsr run …` runs on one
// thread; before, 0 meant omp_get_num_procs() and overrode the environment.
TEST_CASE("core/parallel: thread option 0 follows OMP_NUM_THREADS (the nthreads ICV)") {
  const int saved = omp_get_max_threads();
  for (const int n : {1, 3}) {
    omp_set_num_threads(n);
    CHECK(default_threads() == n);
    CHECK(resolve_threads(0) == n);
    std::atomic<int> team{0};
    parallel_for(64, 0, [&](std::int64_t) { team.store(omp_get_num_threads()); });
    CHECK(team.load() == n);
  }
  CHECK(resolve_threads(5) == 5);  // an explicit count wins
  omp_set_num_threads(saved);
  CHECK(hardware_threads() == omp_get_num_procs());
}
