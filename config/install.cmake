# `cmake --install`: the programs, the systemd unit and sysusers entry, the example configs, the bundled data
# (simulated bench, mechanism examples, datasets) and the documentation, in GNUInstallDirs places
# (README "Running as a service").
include(GNUInstallDirs)

# Where systemd looks for vendor units and sysusers entries, relative to the prefix (/usr/lib/...).
set(METABENCH_SYSTEMD_UNIT_DIR "lib/systemd/system" CACHE STRING "systemd system unit directory (relative to the prefix)")
set(METABENCH_SYSUSERS_DIR "lib/sysusers.d" CACHE STRING "sysusers.d directory (relative to the prefix)")

install(TARGETS metabench metabenchd RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})

set(METABENCH_BIN_DIR "${CMAKE_INSTALL_FULL_BINDIR}")
set(METABENCH_CONFIG_DIR "${CMAKE_INSTALL_FULL_SYSCONFDIR}/metabench")
set(METABENCH_DOC_DIR "${CMAKE_INSTALL_FULL_DOCDIR}")
configure_file(${PROJECT_SOURCE_DIR}/config/systemd/metabenchd.service.in
  ${PROJECT_BINARY_DIR}/config/systemd/metabenchd.service @ONLY)
install(FILES ${PROJECT_BINARY_DIR}/config/systemd/metabenchd.service DESTINATION ${METABENCH_SYSTEMD_UNIT_DIR})
install(FILES ${PROJECT_SOURCE_DIR}/config/systemd/metabench.sysusers.conf
  DESTINATION ${METABENCH_SYSUSERS_DIR} RENAME metabench.conf)

# The example of a real bench goes beside the place the unit reads its config from; the bundled data where
# metabenchd looks for its default (the simulated bench) when it runs installed.
install(FILES ${PROJECT_SOURCE_DIR}/config/bench.example.toml DESTINATION ${CMAKE_INSTALL_SYSCONFDIR}/metabench)
install(FILES ${PROJECT_SOURCE_DIR}/config/bench.sim.toml DESTINATION ${CMAKE_INSTALL_DATADIR}/metabench)
install(DIRECTORY ${PROJECT_SOURCE_DIR}/config/mechanisms ${PROJECT_SOURCE_DIR}/config/datasets
  DESTINATION ${CMAKE_INSTALL_DATADIR}/metabench)

# The README and every component README, at their paths in the tree.
install(FILES ${PROJECT_SOURCE_DIR}/README.md DESTINATION ${CMAKE_INSTALL_DOCDIR})
file(GLOB_RECURSE metabench_component_docs RELATIVE ${PROJECT_SOURCE_DIR}
  ${PROJECT_SOURCE_DIR}/config/*/README.md ${PROJECT_SOURCE_DIR}/sim/*/README.md
  ${PROJECT_SOURCE_DIR}/analysis/*/README.md ${PROJECT_SOURCE_DIR}/drivers/README.md
  ${PROJECT_SOURCE_DIR}/drivers/*/README.md ${PROJECT_SOURCE_DIR}/tests/*/README.md)
foreach(doc IN LISTS metabench_component_docs)
  get_filename_component(doc_dir ${doc} DIRECTORY)
  install(FILES ${PROJECT_SOURCE_DIR}/${doc} DESTINATION ${CMAKE_INSTALL_DOCDIR}/${doc_dir})
endforeach()
