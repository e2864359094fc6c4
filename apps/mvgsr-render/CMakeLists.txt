mvgsr_add_app(mvgsr-render DEPS mvgsr::tools)
