# Optimisation state of a Gaussian model: Adam, learning-rate schedules, initialisation,
# densification/pruning bookkeeping. The training loop (mvgsr-train) builds on it with the
# rasterizer (libs/splat) and the image losses (libs/metrics).
mvgsr_add_library(train DEPS mvgsr::scene mvgsr::recon)
