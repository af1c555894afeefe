cmake_minimum_required(VERSION 3.18)
project(sheris LANGUAGES CXX)

set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
if(NOT CMAKE_BUILD_TYPE)
  set(CMAKE_BUILD_TYPE Release)
endif()

find_package(Python 3.10 COMPONENTS Interpreter Development.Module REQUIRED)

# Eigen comes from the cmeel-eigen build requirement: headers and CMake config under
# <site-packages>/cmeel.prefix, found through the cmeel module of the build environment.
execute_process(
  COMMAND "${Python_EXECUTABLE}" -c "import cmeel, sys; sys.stdout.write(cmeel.__path__[0])"
  OUTPUT_VARIABLE _cmeel_dir RESULT_VARIABLE _cmeel_rc)
if(_cmeel_rc EQUAL 0)
  list(APPEND CMAKE_PREFIX_PATH "${_cmeel_dir}/../cmeel.prefix")
endif()
find_package(Eigen3 3.4 REQUIRED NO_MODULE)

execute_process(
  COMMAND "${Python_EXECUTABLE}" -m nanobind --cmake_dir
  OUTPUT_STRIP_TRAILING_WHITESPACE OUTPUT_VARIABLE nanobind_ROOT)
find_package(nanobind CONFIG REQUIRED)

file(GLOB SHERIS_CORE_SOURCES CONFIGURE_DEPENDS cpp/src/*.cpp)
nanobind_add_module(_core NB_STATIC cpp/bindings/module.cpp ${SHERIS_CORE_SOURCES})
target_include_directories(_core PRIVATE cpp/include)
target_link_libraries(_core PRIVATE Eigen3::Eigen)
target_compile_options(_core PRIVATE -O3 -Wall -Wextra)
# The sources that equal Python's float arithmetic bit for bit: no fused multiply-add, whatever
# the target (one rounding where Python has two).
set_source_files_properties(cpp/src/fbg.cpp cpp/src/fbg_monitor_step.cpp cpp/src/plant.cpp
                            cpp/src/sim_beam.cpp PROPERTIES COMPILE_OPTIONS -ffp-contract=off)
install(TARGETS _core LIBRARY DESTINATION sheris)
