# Installs the build tree into DESTDIR and checks that the programs, the unit, the sysusers entry, the example
# config, the bundled data and every README of the tree are there, and that the unit and the CLI agree on
# where the service's token is.
#
# cmake -DBUILD_DIR=<build> -DSOURCE_DIR=<repo> -DDESTDIR=<scratch dir> -DPREFIX=<install prefix> -P check_install.cmake
foreach(var BUILD_DIR SOURCE_DIR DESTDIR PREFIX)
  if(NOT ${var})
    message(FATAL_ERROR "check_install: pass -D${var}=...")
  endif()
endforeach()

file(REMOVE_RECURSE "${DESTDIR}")
set(ENV{DESTDIR} "${DESTDIR}")
execute_process(COMMAND ${CMAKE_COMMAND} --install "${BUILD_DIR}" RESULT_VARIABLE rc OUTPUT_VARIABLE out
  ERROR_VARIABLE err)
if(NOT rc EQUAL 0)
  message(FATAL_ERROR "cmake --install failed (${rc}):\n${out}\n${err}")
endif()

set(root "${DESTDIR}${PREFIX}")
# etc/ under /usr/local, /etc for the prefix /usr (GNUInstallDirs).
if(PREFIX STREQUAL "/usr")
  set(etc "${DESTDIR}/etc")
else()
  set(etc "${root}/etc")
endif()
set(expected
  "${root}/bin/metabench" "${root}/bin/metabenchd"
  "${root}/lib/systemd/system/metabenchd.service" "${root}/lib/sysusers.d/metabench.conf"
  "${etc}/metabench/bench.example.toml"
  "${root}/share/metabench/bench.sim.toml" "${root}/share/metabench/mechanisms/four_bar.json"
  "${root}/share/metabench/datasets/thesis_fig6_11_fold_row.json"
  "${root}/share/doc/metabench/README.md")
# Every README of the source tree, at its own path under the doc directory.
file(GLOB_RECURSE readmes RELATIVE "${SOURCE_DIR}" "${SOURCE_DIR}/*/README.md")
set(component_docs 0)
foreach(doc IN LISTS readmes)
  if(doc MATCHES "^(build|\\.git)")
    continue()
  endif()
  list(APPEND expected "${root}/share/doc/metabench/${doc}")
  math(EXPR component_docs "${component_docs} + 1")
endforeach()
if(component_docs LESS 10)
  message(FATAL_ERROR "check_install: found only ${component_docs} component READMEs under ${SOURCE_DIR}")
endif()

set(failures "")
foreach(f IN LISTS expected)
  if(NOT EXISTS "${f}")
    string(APPEND failures "  missing: ${f}\n")
  endif()
endforeach()
foreach(program metabench metabenchd)
  if(EXISTS "${root}/bin/${program}" AND NOT IS_DIRECTORY "${root}/bin/${program}")
    execute_process(COMMAND "${root}/bin/${program}" --help RESULT_VARIABLE help_rc OUTPUT_QUIET ERROR_QUIET)
    if(NOT help_rc EQUAL 0)
      string(APPEND failures "  ${root}/bin/${program} --help exits ${help_rc}\n")
    endif()
  endif()
endforeach()

# The unit starts the installed daemon and writes the token where the CLI looks for the service's.
set(unit "${root}/lib/systemd/system/metabenchd.service")
if(EXISTS "${unit}")
  file(READ "${unit}" text)
  foreach(needle "ExecStart=${PREFIX}/bin/metabenchd " "StateDirectory=metabench" "--token-file %S/metabench/token"
                 "--token-group-readable" "Restart=on-failure" "User=metabench")
    string(FIND "${text}" "${needle}" at)
    if(at EQUAL -1)
      string(APPEND failures "  ${unit} lacks '${needle}'\n")
    endif()
  endforeach()
endif()
if(EXISTS "${root}/bin/metabench")
  file(STRINGS "${root}/bin/metabench" service_token REGEX "^/var/lib/metabench/token$")
  if(NOT service_token)
    string(APPEND failures "  metabench does not look for the service's token at /var/lib/metabench/token\n")
  endif()
endif()

if(failures)
  message(FATAL_ERROR "check_install:\n${failures}")
endif()
message(STATUS "check_install: ${root}: programs, unit, sysusers entry, example config, data and ${component_docs} component READMEs")
