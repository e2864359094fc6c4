mvgsr_add_library(geometry DEPS mvgsr::core Eigen3::Eigen)
