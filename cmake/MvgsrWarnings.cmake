# Project-wide compile settings applied through an interface target, so every library and app
# gets the same warnings, sanitizer and CPU flags without touching global CMAKE_CXX_FLAGS.
add_library(mvgsr_options INTERFACE)
add_library(mvgsr::options ALIAS mvgsr_options)
target_compile_options(mvgsr_options INTERFACE -Wall -Wextra -Wpedantic -Wshadow=local
                       -Wno-missing-field-initializers
                       # GCC 12 false positive inside Eigen 3.4 AVX-512 packet code (_mm512_extractf64x4_pd).
                       -Wno-maybe-uninitialized)
if(MVGSR_WERROR)
  target_compile_options(mvgsr_options INTERFACE -Werror)
endif()
if(MVGSR_NATIVE)
  # CI machines may lack AVX-512: building for the machine that runs the build is the dispatch.
  target_compile_options(mvgsr_options INTERFACE -march=native)
endif()
if(MVGSR_SANITIZE)
  target_compile_options(mvgsr_options INTERFACE -fsanitize=address,undefined
                         -fno-omit-frame-pointer -fno-sanitize-recover=undefined)
  target_link_options(mvgsr_options INTERFACE -fsanitize=address,undefined)
endif()

# mvgsr_add_library(<name> DEPS <public deps...> PRIVATE_DEPS <private deps...>)
# Creates target mvgsr_<name> (alias mvgsr::<name>) from libs/<name>/src/*.cpp with the rooted
# include directory libs/<name>/include (headers included as "mvgsr/<name>/x.h").
function(mvgsr_add_library name)
  cmake_parse_arguments(ARG "" "" "DEPS;PRIVATE_DEPS" ${ARGN})
  file(GLOB srcs CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/src/*.cpp)
  add_library(mvgsr_${name} STATIC ${srcs})
  add_library(mvgsr::${name} ALIAS mvgsr_${name})
  target_include_directories(mvgsr_${name} PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
  target_link_libraries(mvgsr_${name} PUBLIC ${ARG_DEPS} PRIVATE mvgsr::options ${ARG_PRIVATE_DEPS})
endfunction()

function(mvgsr_add_app name)
  cmake_parse_arguments(ARG "" "" "DEPS" ${ARGN})
  add_executable(${name} ${CMAKE_CURRENT_SOURCE_DIR}/main.cpp)
  target_link_libraries(${name} PRIVATE mvgsr::options ${ARG_DEPS})
  set_target_properties(${name} PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${PROJECT_BINARY_DIR}/bin)
endfunction()
