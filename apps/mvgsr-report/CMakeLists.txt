mvgsr_add_app(mvgsr-report DEPS mvgsr::tools)
# The web bundle the report inlines: web/scripts/build.sh writes it to the source tree's web/dist,
# which the tool finds through this path (after --web-dir, $MVGSR_WEB_DIR and
# <bin>/../share/mvgsr/web). Building it needs Node.js and npm, so it is not part of `all`:
# `cmake --build <dir> --target mvgsr-web` or web/scripts/build.sh (demo.sh and test.sh run it).
# (libs/tools compiles the path in: tools::default_web_dirs.)
find_program(MVGSR_NPM npm)
if(MVGSR_NPM)
  add_custom_target(mvgsr-web
    COMMAND ${PROJECT_SOURCE_DIR}/web/scripts/build.sh
    WORKING_DIRECTORY ${PROJECT_SOURCE_DIR}/web
    COMMENT "Building the web bundle (npm ci + esbuild) into web/dist"
    VERBATIM USES_TERMINAL)
endif()
