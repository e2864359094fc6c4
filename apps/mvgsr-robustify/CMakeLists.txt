mvgsr_add_app(mvgsr-robustify DEPS mvgsr::tools)
