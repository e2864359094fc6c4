# Reconstruction stages and their evaluation: geometry metrics, TSDF fusion and marching cubes.
find_package(nanoflann REQUIRED)
mvgsr_add_library(recon DEPS mvgsr::geometry PRIVATE_DEPS nanoflann::nanoflann)
