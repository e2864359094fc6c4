mvgsr_add_app(mvgsr-train DEPS mvgsr::tools)
