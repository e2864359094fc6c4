# Reconstruction stages and their evaluation (geometry metrics now; TSDF mesh and masks later).
find_package(nanoflann REQUIRED)
mvgsr_add_library(recon DEPS mvgsr::geometry PRIVATE_DEPS nanoflann::nanoflann)
