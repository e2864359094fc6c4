# Dense image features for the distractor-mask stage: DINOv2 (safetensors weights, Eigen GEMMs)
# and a builtin weight-free descriptor.
mvgsr_add_library(features DEPS mvgsr::io)
