mvgsr_add_app(mvgsr DEPS mvgsr::tools)
