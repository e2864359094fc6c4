mvgsr_add_library(scene DEPS mvgsr::geometry)
