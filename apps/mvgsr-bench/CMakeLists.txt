mvgsr_add_app(mvgsr-bench DEPS mvgsr::tools)
