mvgsr_add_app(mvgsr-import DEPS mvgsr::tools)
