# Installs the build tree into DESTDIR and runs `systemd-analyze verify` on the installed unit, with its
# ExecStart= pointed at the installed daemon under DESTDIR (verify checks that the program exists). Any
# message about the unit (an unknown key, a bad value) fails the test. When systemd-analyze is missing or
# cannot verify even a trivial unit here (a container without systemd's own units), the script says
# "SKIPPED: why" and ctest counts the test as skipped (SKIP_REGULAR_EXPRESSION).
#
# cmake -DBUILD_DIR=<build> -DDESTDIR=<scratch dir> -DPREFIX=<install prefix> -P verify_unit.cmake
foreach(var BUILD_DIR DESTDIR PREFIX)
  if(NOT ${var})
    message(FATAL_ERROR "verify_unit: pass -D${var}=...")
  endif()
endforeach()

find_program(analyze systemd-analyze)
if(NOT analyze)
  message("SKIPPED: systemd-analyze not found (Debian package systemd)")
  return()
endif()
file(REMOVE_RECURSE "${DESTDIR}")
file(MAKE_DIRECTORY "${DESTDIR}/check")
set(probe "${DESTDIR}/check/metabench-probe.service")
file(WRITE "${probe}" "[Unit]\nDescription=probe\n[Service]\nExecStart=${CMAKE_COMMAND} -E true\n")
execute_process(COMMAND ${analyze} verify --man=no "${probe}" RESULT_VARIABLE probe_rc OUTPUT_VARIABLE probe_out
  ERROR_VARIABLE probe_err)
if(NOT probe_rc EQUAL 0)
  message("SKIPPED: systemd-analyze cannot verify a trivial unit here (${probe_rc}): ${probe_out}${probe_err}")
  return()
endif()

set(ENV{DESTDIR} "${DESTDIR}/root")
execute_process(COMMAND ${CMAKE_COMMAND} --install "${BUILD_DIR}" RESULT_VARIABLE rc OUTPUT_QUIET ERROR_VARIABLE err)
if(NOT rc EQUAL 0)
  message(FATAL_ERROR "cmake --install failed (${rc}): ${err}")
endif()
set(installed "${DESTDIR}/root${PREFIX}/lib/systemd/system/metabenchd.service")
file(READ "${installed}" unit)
string(FIND "${unit}" "ExecStart=${PREFIX}/bin/metabenchd " at)
if(at EQUAL -1)
  message(FATAL_ERROR "${installed}: ExecStart= does not start ${PREFIX}/bin/metabenchd")
endif()
string(REPLACE "ExecStart=${PREFIX}/bin/metabenchd " "ExecStart=${DESTDIR}/root${PREFIX}/bin/metabenchd " unit "${unit}")
file(WRITE "${DESTDIR}/check/metabenchd.service" "${unit}")
execute_process(COMMAND ${analyze} verify --man=no "${DESTDIR}/check/metabenchd.service" RESULT_VARIABLE rc
  OUTPUT_VARIABLE out ERROR_VARIABLE err)
if(NOT rc EQUAL 0 OR NOT "${out}${err}" STREQUAL "")
  message(FATAL_ERROR "systemd-analyze verify metabenchd.service (${rc}):\n${out}${err}")
endif()
message(STATUS "systemd-analyze verify: metabenchd.service is clean")
