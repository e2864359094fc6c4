# Dependency DAG (PUBLIC links): core -> geometry -> scene -> io -> splat -> synth -> tools
# (splat needs only geometry; tools links it).
foreach(module core metrics geometry scene io splat synth recon features train tools view)
  file(GLOB module_srcs ${CMAKE_CURRENT_SOURCE_DIR}/${module}/src/*.cpp)
  if(module_srcs)
    add_subdirectory(${module})
  endif()
endforeach()
