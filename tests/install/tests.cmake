# `cmake --install` and the systemd unit (README "Running as a service"): both install the built tree into a
# temporary DESTDIR of their own under the build directory.
add_test(NAME install_tree COMMAND ${CMAKE_COMMAND} -DBUILD_DIR=${PROJECT_BINARY_DIR} -DSOURCE_DIR=${PROJECT_SOURCE_DIR}
  -DDESTDIR=${CMAKE_CURRENT_BINARY_DIR}/install-tree -DPREFIX=${CMAKE_INSTALL_PREFIX}
  -P ${CMAKE_CURRENT_SOURCE_DIR}/install/check_install.cmake)
set_tests_properties(install_tree PROPERTIES LABELS unit TIMEOUT 120)
add_test(NAME systemd_unit_verify COMMAND ${CMAKE_COMMAND} -DBUILD_DIR=${PROJECT_BINARY_DIR}
  -DDESTDIR=${CMAKE_CURRENT_BINARY_DIR}/install-unit -DPREFIX=${CMAKE_INSTALL_PREFIX}
  -P ${CMAKE_CURRENT_SOURCE_DIR}/install/verify_unit.cmake)
# "SKIPPED: why" when systemd-analyze is missing or cannot run here.
set_tests_properties(systemd_unit_verify PROPERTIES LABELS unit TIMEOUT 120 SKIP_REGULAR_EXPRESSION "SKIPPED:")
