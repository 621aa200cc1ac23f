# stages/: one library per stage (capture, network, detect, aam, track, features,
# resample, avatar). A stage knows its inputs and outputs, never the graph.
foreach(stage capture network detect aam track features resample avatar)
  if(EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/${stage}/CMakeLists.txt)
    add_subdirectory(${stage})
  endif()
endforeach()
