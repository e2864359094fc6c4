# Optimisation of a Gaussian model: Adam, learning-rate schedules, initialisation,
# densification/pruning bookkeeping, and the training loop over the rasterizer (libs/splat) and
# the image losses (libs/metrics).
mvgsr_add_library(train DEPS mvgsr::scene mvgsr::recon mvgsr::splat mvgsr::metrics)
# Nothing here reads errno after a math call. With errno semantics GCC guards every sqrt with a
# branch to the library call, and that branch keeps Adam's loops from vectorising.
target_compile_options(mvgsr_train PRIVATE -fno-math-errno)
