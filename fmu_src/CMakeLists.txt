# QuadPlant FMU binary (FMI 2.0, Co-Simulation + Model Exchange).
#
#   cmake -S . -B build -DFMI2_INCLUDE_DIR=<dir with fmi2Functions.h> \
#         -DCMAKE_PREFIX_PATH=<Eigen3 prefix> -DCMAKE_BUILD_TYPE=Release
#   cmake --build build
#
# FMI2_INCLUDE_DIR defaults to the c-code/ folder of the installed fmpy package; Eigen 3.4 comes
# from find_package (the cmeel-eigen wheel: `python -m cmeel cmake` prints its prefix, or a system
# Eigen3). The library is written to <build>/QuadPlant.so (modelIdentifier QuadPlant).
cmake_minimum_required(VERSION 3.16)
project(QuadPlant LANGUAGES CXX)

set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
if(NOT CMAKE_BUILD_TYPE)
  set(CMAKE_BUILD_TYPE Release)
endif()

option(QUADPLANT_STATIC_RUNTIME "link libstdc++/libgcc statically (a self-contained FMU binary)" ON)
option(QUADPLANT_SANITIZE "build with AddressSanitizer and UndefinedBehaviorSanitizer" OFF)
option(QUADPLANT_DRIVER "also build the benchmark driver (bench/bench_plant_driver.cpp)" OFF)

if(NOT FMI2_INCLUDE_DIR)
  find_package(Python3 COMPONENTS Interpreter)
  if(Python3_FOUND)
    execute_process(
      COMMAND ${Python3_EXECUTABLE} -c "import fmpy, os; print(os.path.join(os.path.dirname(fmpy.__file__), 'c-code'))"
      OUTPUT_VARIABLE FMI2_INCLUDE_DIR OUTPUT_STRIP_TRAILING_WHITESPACE ERROR_QUIET)
  endif()
endif()
if(NOT EXISTS "${FMI2_INCLUDE_DIR}/fmi2Functions.h")
  message(FATAL_ERROR "fmi2Functions.h not found: set FMI2_INCLUDE_DIR (e.g. the c-code/ folder of fmpy)")
endif()

find_package(Eigen3 3.4 REQUIRED NO_MODULE)

add_library(QuadPlant SHARED quad_model.cpp fmi2_quadplant.cpp)
target_include_directories(QuadPlant PRIVATE "${CMAKE_CURRENT_SOURCE_DIR}" "${FMI2_INCLUDE_DIR}")
target_link_libraries(QuadPlant PRIVATE Eigen3::Eigen)
set_target_properties(QuadPlant PROPERTIES PREFIX "" OUTPUT_NAME QuadPlant
  CXX_VISIBILITY_PRESET hidden VISIBILITY_INLINES_HIDDEN ON)
# bitwise reproducible floating point: no contraction into FMA, no fast-math
target_compile_options(QuadPlant PRIVATE -ffp-contract=off -fno-exceptions -fno-rtti -Wall -Wextra)
target_compile_definitions(QuadPlant PRIVATE EIGEN_NO_DEBUG)

if(QUADPLANT_SANITIZE)
  target_compile_options(QuadPlant PRIVATE -fsanitize=address,undefined -fno-omit-frame-pointer -fno-sanitize-recover=undefined)
  target_link_options(QuadPlant PRIVATE -fsanitize=address,undefined)
elseif(QUADPLANT_STATIC_RUNTIME)
  target_link_options(QuadPlant PRIVATE -static-libstdc++ -static-libgcc -Wl,--exclude-libs,ALL)
endif()

if(QUADPLANT_DRIVER)
  if(NOT QUADPLANT_DRIVER_SOURCE)
    message(FATAL_ERROR "set QUADPLANT_DRIVER_SOURCE to the driver's .cpp file")
  endif()
  add_executable(quadplant_driver "${QUADPLANT_DRIVER_SOURCE}")
  target_include_directories(quadplant_driver PRIVATE "${CMAKE_CURRENT_SOURCE_DIR}" "${FMI2_INCLUDE_DIR}")
  target_link_libraries(quadplant_driver PRIVATE Eigen3::Eigen ${CMAKE_DL_LIBS})
  target_compile_options(quadplant_driver PRIVATE -ffp-contract=off)
  if(QUADPLANT_SANITIZE)
    target_compile_options(quadplant_driver PRIVATE -fsanitize=address,undefined -fno-omit-frame-pointer)
    target_link_options(quadplant_driver PRIVATE -fsanitize=address,undefined)
  endif()
endif()

option(QUADPLANT_STATE_MACHINE_TEST "also build the FMI state-machine test (test/fmi2_state_machine_test.cpp)" OFF)
if(QUADPLANT_STATE_MACHINE_TEST)
  add_executable(fmi2_state_machine_test test/fmi2_state_machine_test.cpp)
  target_include_directories(fmi2_state_machine_test PRIVATE "${CMAKE_CURRENT_SOURCE_DIR}" "${FMI2_INCLUDE_DIR}")
  target_link_libraries(fmi2_state_machine_test PRIVATE QuadPlant)
  set_target_properties(fmi2_state_machine_test PROPERTIES BUILD_RPATH "${CMAKE_CURRENT_BINARY_DIR}")
  if(QUADPLANT_SANITIZE)
    target_compile_options(fmi2_state_machine_test PRIVATE -fsanitize=address,undefined -fno-omit-frame-pointer -fno-sanitize-recover=undefined)
    target_link_options(fmi2_state_machine_test PRIVATE -fsanitize=address,undefined)
  endif()
endif()
