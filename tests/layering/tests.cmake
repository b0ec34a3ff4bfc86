# The layering rule of the README, checked on the sources' includes and the library targets' links.
set(layering_links "")
foreach(folder config sim drivers analysis daemon)
  list(APPEND layering_links "-DLINKS_${folder}=$<JOIN:$<TARGET_PROPERTY:metabench_${folder},LINK_LIBRARIES>,|>")
endforeach()
add_test(NAME layering COMMAND ${CMAKE_COMMAND} -DSOURCE_DIR=${PROJECT_SOURCE_DIR} ${layering_links}
  -P ${CMAKE_CURRENT_SOURCE_DIR}/layering/check_layering.cmake)
set_tests_properties(layering PROPERTIES LABELS unit TIMEOUT 60)
