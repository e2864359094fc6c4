# Typed entry points of every CLI stage (run_import, run_synth, ...): apps and tests call these.
mvgsr_add_library(tools DEPS mvgsr::io mvgsr::synth mvgsr::metrics mvgsr::recon mvgsr::splat mvgsr::train mvgsr::features PRIVATE_DEPS opencv_imgcodecs)
# The report's default web bundle: the source tree's web/dist (tools::default_web_dirs).
target_compile_definitions(mvgsr_tools PRIVATE MVGSR_WEB_DIST_DIR="${PROJECT_SOURCE_DIR}/web/dist")
