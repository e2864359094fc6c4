mvgsr_add_app(mvgsr-eval DEPS mvgsr::tools)
