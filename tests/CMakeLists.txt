include(doctest)
add_library(mvgsr_test_main OBJECT doctest_main.cpp)
target_link_libraries(mvgsr_test_main PUBLIC doctest::doctest)

# One test binary per module: tests/<module>/*_test.cpp -> mvgsr_test_<module>.
file(GLOB modules LIST_DIRECTORIES true CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*)
foreach(dir ${modules})
  if(NOT IS_DIRECTORY ${dir})
    continue()
  endif()
  get_filename_component(module ${dir} NAME)
  file(GLOB srcs CONFIGURE_DEPENDS ${dir}/*_test.cpp)
  if(NOT srcs)
    continue()
  endif()
  set(target mvgsr_test_${module})
  add_executable(${target} ${srcs} $<TARGET_OBJECTS:mvgsr_test_main>)
  target_include_directories(${target} PRIVATE ${CMAKE_CURRENT_SOURCE_DIR})
  target_link_libraries(${target} PRIVATE mvgsr::options $<IF:$<TARGET_EXISTS:mvgsr::tools>,mvgsr::tools,mvgsr::io> doctest::doctest opencv_imgcodecs)
  target_compile_definitions(${target} PRIVATE
    MVGSR_SOURCE_DIR="${PROJECT_SOURCE_DIR}"
    MVGSR_BINARY_DIR="${PROJECT_BINARY_DIR}"
    MVGSR_SHARED_DATA_DIR="${PROJECT_SOURCE_DIR}/../shared/data")
  if(module STREQUAL "splat")
    # simd_test.cpp compares the build's implementation of src/simd16.h with the portable one,
    # built with the library's floating-point flags.
    target_include_directories(${target} PRIVATE ${PROJECT_SOURCE_DIR}/libs/splat/src)
    target_compile_options(${target} PRIVATE -ffp-contract=off)
  endif()
  if(module STREQUAL "view")
    # The viewer's renderer needs OpenGL: these tests run through surfaceless EGL (label gl).
    target_link_libraries(${target} PRIVATE mvgsr::view)
    doctest_discover_tests(${target} TEST_PREFIX "" PROPERTIES LABELS "view;gl")
  else()
    doctest_discover_tests(${target} TEST_PREFIX "" PROPERTIES LABELS ${module})
  endif()
endforeach()
