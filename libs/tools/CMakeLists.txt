# Typed entry points of every CLI stage (run_import, run_synth, ...): apps and tests call these.
mvgsr_add_library(tools DEPS mvgsr::io mvgsr::synth mvgsr::metrics mvgsr::recon mvgsr::splat mvgsr::train mvgsr::features PRIVATE_DEPS opencv_imgcodecs)
