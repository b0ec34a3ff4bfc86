# Benchmarks: built with the tests, run by hand (see README "Benchmarks"). Not part of ctest.
find_package(benchmark REQUIRED)
include(acquisition.cmake)
include(mechanism.cmake)
include(tracking.cmake)
include(drivers.cmake)
include(api.cmake)
include(import.cmake)
include(durability.cmake)
