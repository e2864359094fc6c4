mvgsr_add_app(mvgsr-mesh DEPS mvgsr::tools)
