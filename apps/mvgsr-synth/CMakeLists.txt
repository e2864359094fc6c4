mvgsr_add_app(mvgsr-synth DEPS mvgsr::tools)
