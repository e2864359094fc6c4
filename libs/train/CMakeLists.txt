# Optimisation of a Gaussian model: Adam, learning-rate schedules, initialisation,
# densification/pruning bookkeeping, and the training loop over the rasterizer (libs/splat) and
# the image losses (libs/metrics).
mvgsr_add_library(train DEPS mvgsr::scene mvgsr::recon mvgsr::splat mvgsr::metrics)
