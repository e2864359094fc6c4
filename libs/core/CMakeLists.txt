mvgsr_add_library(core
  DEPS tl::expected nlohmann_json::nlohmann_json fmt::fmt
  PRIVATE_DEPS OpenMP::OpenMP_CXX)
target_compile_definitions(mvgsr_core PRIVATE MVGSR_VERSION_STRING="${PROJECT_VERSION}")
# parallel.h uses OpenMP pragmas in templates, so users compile them too.
target_link_libraries(mvgsr_core PUBLIC OpenMP::OpenMP_CXX)
