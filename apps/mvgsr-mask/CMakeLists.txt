mvgsr_add_app(mvgsr-mask DEPS mvgsr::tools)
