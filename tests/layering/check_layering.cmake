# Checks the README's layering rule, "config <- sim <- drivers, analysis <- daemon; nothing depends on daemon",
# against the tree: every `#include "<folder>/..."` in a library folder's sources, and every metabench_*
# library the folder's target links, must be the folder itself or one it may depend on.
#
# cmake -DSOURCE_DIR=<repo> [-DLINKS_<folder>=<lib>|<lib>...] -P check_layering.cmake
# The rule below is the README's; the README sentence is checked as well, so the two change together.

set(rule_sentence "Dependencies run one way: `config` ← `sim` ← `drivers`, `analysis` ← `daemon`. Nothing depends on `daemon`.")
set(folders config sim drivers analysis daemon)
set(allowed_config config)
set(allowed_sim config sim)
set(allowed_drivers config sim drivers)
set(allowed_analysis config sim analysis)
set(allowed_daemon config sim drivers analysis daemon)

if(NOT SOURCE_DIR)
  message(FATAL_ERROR "check_layering: pass -DSOURCE_DIR=<repository root>")
endif()

set(failures "")

file(READ "${SOURCE_DIR}/README.md" readme)
string(FIND "${readme}" "${rule_sentence}" at)
if(at EQUAL -1)
  string(APPEND failures "  README.md no longer states the rule this check encodes (\"${rule_sentence}\"): update tests/layering/check_layering.cmake with it\n")
endif()

foreach(folder IN LISTS folders)
  if(NOT IS_DIRECTORY "${SOURCE_DIR}/${folder}")
    string(APPEND failures "  folder ${folder}/ is missing\n")
    continue()
  endif()
  file(GLOB_RECURSE sources RELATIVE "${SOURCE_DIR}" "${SOURCE_DIR}/${folder}/*.h" "${SOURCE_DIR}/${folder}/*.hpp"
       "${SOURCE_DIR}/${folder}/*.cpp" "${SOURCE_DIR}/${folder}/*.cc")
  foreach(source IN LISTS sources)
    file(STRINGS "${SOURCE_DIR}/${source}" includes REGEX "^[ \t]*#[ \t]*include[ \t]*\"[A-Za-z0-9_]+/")
    foreach(line IN LISTS includes)
      string(REGEX REPLACE "^[ \t]*#[ \t]*include[ \t]*\"([A-Za-z0-9_]+)/.*$" "\\1" target "${line}")
      list(FIND folders "${target}" known)
      if(known EQUAL -1)
        continue()  # not a library folder (e.g. a vendored or generated header)
      endif()
      list(FIND allowed_${folder} "${target}" ok)
      if(ok EQUAL -1)
        string(STRIP "${line}" line)
        string(APPEND failures "  ${source}: ${line} (${folder} may use only: ${allowed_${folder}})\n")
      endif()
    endforeach()
  endforeach()

  if(DEFINED LINKS_${folder})
    string(REPLACE "|" ";" links "${LINKS_${folder}}")
    foreach(lib IN LISTS links)
      if(lib MATCHES "^metabench_([a-z]+)$")
        set(target "${CMAKE_MATCH_1}")
        list(FIND folders "${target}" known)
        list(FIND allowed_${folder} "${target}" ok)
        if(NOT known EQUAL -1 AND ok EQUAL -1)
          string(APPEND failures "  metabench_${folder} links ${lib} (${folder} may use only: ${allowed_${folder}})\n")
        endif()
      endif()
    endforeach()
  endif()
endforeach()

if(failures)
  message(FATAL_ERROR "layering rule broken:\n${failures}")
endif()
message(STATUS "layering: every include and link follows ${rule_sentence}")
