mvgsr_add_library(synth DEPS mvgsr::io)
