mvgsr_add_app(mvgsr-convert DEPS mvgsr::tools)
