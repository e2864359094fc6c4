# Dependency DAG (PUBLIC links): core -> geometry -> scene -> io -> synth -> tools.
foreach(module core geometry scene io synth recon tools)
  file(GLOB module_srcs ${CMAKE_CURRENT_SOURCE_DIR}/${module}/src/*.cpp)
  if(module_srcs)
    add_subdirectory(${module})
  endif()
endforeach()
