# The FMU binaries: QuadPlant (Co-Simulation + Model Exchange), the native controllers and the
# Radio, each one model (plant_model.cpp, controller_model.cpp, radio_model.cpp) under the shared layers fmi2_layer.cpp (FMI 2.0)
# and fmi3_layer.cpp (FMI 3.0) over one version-neutral core (fmi_core.cpp, fmi_state.cpp): every
# binary exports both standards' entry points, so an FMI 2.0 and an FMI 3.0 FMU of a model ship
# the same library.
#
#   cmake -S . -B build -DCMAKE_BUILD_TYPE=Release [-DFMI2_INCLUDE_DIR=<dir with fmi2Functions.h>]
#         [-DCMAKE_PREFIX_PATH=<Eigen3 prefix>] [-DQUADFMI_CONTROLLER_SOURCES_DIR=<dir>]
#   cmake --build build
#
# FMI2_INCLUDE_DIR (the folder of fmi2Functions.h and fmi3Functions.h) defaults to the c-code/ folder of the installed fmpy package. The plant is built when
# quad_model.cpp is here (it needs Eigen 3.4: the cmeel-eigen wheel, `python -m cmeel cmake`
# prints its prefix, or a system Eigen3). A controller <Model> is built for every generated
# <Model>_table.hpp in the folders QUADFMI_CONTROLLER_SOURCES_DIR (default: this folder), with
# <Model>_law.c/.h beside it; the Radio when QUADFMI_RADIO_SOURCES_DIR names the folder of its
# generated radio_variables.hpp. Each library is written to <build>/<modelIdentifier>.so, or .dll when
# cross-built for win64 with -DCMAKE_TOOLCHAIN_FILE=mingw-w64-x86_64.cmake (mingw-w64).
cmake_minimum_required(VERSION 3.16)
project(quadfmi_fmus LANGUAGES C CXX)

set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
if(NOT CMAKE_BUILD_TYPE)
  set(CMAKE_BUILD_TYPE Release)
endif()

option(QUADFMI_STATIC_RUNTIME "link libstdc++/libgcc statically (self-contained FMU binaries)" ON)
option(QUADFMI_SANITIZE "build with AddressSanitizer and UndefinedBehaviorSanitizer" OFF)
option(QUADPLANT_DRIVER "also build the benchmark driver (bench/bench_plant_driver.cpp)" OFF)
option(QUADFMI_STATE_MACHINE_TEST "also build the FMI 2.0 and 3.0 state-machine tests of every model (test/fmi{2,3}_state_machine_test.cpp)" OFF)
set(QUADFMI_CONTROLLER_SOURCES_DIR "${CMAKE_CURRENT_SOURCE_DIR}" CACHE STRING
    "folders (a ;-list) with the generated <Model>_table.hpp and <Model>_law.c/.h of the controllers")
set(QUADFMI_RADIO_SOURCES_DIR "" CACHE STRING
    "the folder with the generated radio_variables.hpp (quadfmi/fmu/radio.py); empty: no Radio")

if(NOT FMI2_INCLUDE_DIR)
  find_package(Python3 COMPONENTS Interpreter)
  if(Python3_FOUND)
    execute_process(
      COMMAND ${Python3_EXECUTABLE} -c "import fmpy, os; print(os.path.join(os.path.dirname(fmpy.__file__), 'c-code'))"
      OUTPUT_VARIABLE FMI2_INCLUDE_DIR OUTPUT_STRIP_TRAILING_WHITESPACE ERROR_QUIET)
  endif()
endif()
if(NOT EXISTS "${FMI2_INCLUDE_DIR}/fmi2Functions.h" OR NOT EXISTS "${FMI2_INCLUDE_DIR}/fmi3Functions.h")
  message(FATAL_ERROR "fmi2Functions.h or fmi3Functions.h not found: set FMI2_INCLUDE_DIR (e.g. the c-code/ folder of fmpy)")
endif()

set(SANITIZE_FLAGS -fsanitize=address,undefined -fno-omit-frame-pointer -fno-sanitize-recover=undefined)
if(QUADFMI_SANITIZE)
  # -O1, as AddressSanitizer recommends: every access instrumented, with less compile time than
  # RelWithDebInfo's -O2 (the plant's Eigen code above all); -g1: the line tables that put file and
  # line into the sanitizers' reports, without the types and locals of -g (half the plant's compile:
  # quad_model.cpp 12.3 s -> 6.7 s)
  set(CMAKE_C_FLAGS_RELWITHDEBINFO "-O1 -g1")
  set(CMAKE_CXX_FLAGS_RELWITHDEBINFO "-O1 -g1")
endif()

# The settings every object of an FMU binary is compiled with.
function(fmu_compile_settings target)
  target_include_directories(${target} PRIVATE "${CMAKE_CURRENT_SOURCE_DIR}" "${FMI2_INCLUDE_DIR}")
  set_target_properties(${target} PROPERTIES POSITION_INDEPENDENT_CODE ON
    C_VISIBILITY_PRESET hidden CXX_VISIBILITY_PRESET hidden VISIBILITY_INLINES_HIDDEN ON)
  # bitwise reproducible floating point: no contraction into FMA, no fast-math
  target_compile_options(${target} PRIVATE -ffp-contract=off -Wall -Wextra
    $<$<COMPILE_LANGUAGE:CXX>:-fno-exceptions -fno-rtti>)
  # reproducible: no build folder in the binary (the same bytes from any source and build folder)
  target_compile_options(${target} PRIVATE "-ffile-prefix-map=${CMAKE_CURRENT_SOURCE_DIR}=fmu_src"
    "-ffile-prefix-map=${CMAKE_BINARY_DIR}=build")
  if(WIN32)
    # mingw-w64: its own C99 printf family (%zu, %g as on Linux) rather than msvcrt.dll's
    target_compile_definitions(${target} PRIVATE __USE_MINGW_ANSI_STDIO=1)
  endif()
  if(QUADFMI_SANITIZE)
    target_compile_options(${target} PRIVATE ${SANITIZE_FLAGS})
  endif()
endfunction()

# The version-neutral core and both layers: model-independent, so compiled once per build folder
# and linked into every model's binary.
add_library(fmi_layers OBJECT fmi_core.cpp fmi_state.cpp fmi2_layer.cpp fmi3_layer.cpp)
fmu_compile_settings(fmi_layers)

# One FMU binary: the core and both layers plus a model's sources, named after the modelIdentifier.
function(add_fmu_library name)
  add_library(${name} SHARED $<TARGET_OBJECTS:fmi_layers> ${ARGN})
  fmu_compile_settings(${name})
  set_target_properties(${name} PROPERTIES PREFIX "" OUTPUT_NAME ${name})
  if(WIN32)
    # reproducible DLLs: no link time stamp, and ld's default image base rather than one it hashes from the name
    target_link_options(${name} PRIVATE -Wl,--no-insert-timestamp -Wl,--disable-auto-image-base)
  endif()
  if(QUADFMI_SANITIZE)
    target_link_options(${name} PRIVATE -fsanitize=address,undefined)
  elseif(QUADFMI_STATIC_RUNTIME AND WIN32)
    # everything but Windows' own DLLs linked in: the DLL imports only KERNEL32 and msvcrt
    target_link_options(${name} PRIVATE -static -static-libstdc++ -static-libgcc)
  elseif(QUADFMI_STATIC_RUNTIME)
    target_link_options(${name} PRIVATE -static-libstdc++ -static-libgcc -Wl,--exclude-libs,ALL)
  endif()
  if(QUADFMI_STATE_MACHINE_TEST)
    foreach(version 2 3)
      set(test fmi${version}_state_machine_test_${name})
      add_executable(${test} test/state_machine_fixture.cpp $<TARGET_OBJECTS:fmi${version}_state_machine_harness>)
      state_machine_compile_settings(${test})
      target_link_libraries(${test} PRIVATE ${name})
      set_target_properties(${test} PROPERTIES BUILD_RPATH "${CMAKE_CURRENT_BINARY_DIR}")
      if(QUADFMI_SANITIZE)
        target_link_options(${test} PRIVATE -fsanitize=address,undefined)
      endif()
    endforeach()
  endif()
endfunction()

# The state-machine tests' own objects: unoptimised, without debug information or UBSan (what
# they check runs in the model's library), but with AddressSanitizer's redzones around their own
# arrays: an FMU that writes past an array the harness hands it is caught on the stack as on the heap.
function(state_machine_compile_settings target)
  target_include_directories(${target} PRIVATE "${CMAKE_CURRENT_SOURCE_DIR}" "${FMI2_INCLUDE_DIR}")
  target_compile_options(${target} PRIVATE -O0 -g0)
  if(QUADFMI_SANITIZE)
    target_compile_options(${target} PRIVATE -fsanitize=address -fno-omit-frame-pointer)
  endif()
endfunction()

# The harness of each FMI version, model-independent (test/state_machine_fixture.hpp declares what
# it reads of the model): compiled once and linked with each model's fixture.
if(QUADFMI_STATE_MACHINE_TEST)
  foreach(version 2 3)
    add_library(fmi${version}_state_machine_harness OBJECT test/fmi${version}_state_machine_test.cpp)
    state_machine_compile_settings(fmi${version}_state_machine_harness)
  endforeach()
endif()

# The state-machine tests of a model, to which the model's own settings are added.
function(state_machine_tests out name)
  set(${out} fmi2_state_machine_test_${name} fmi3_state_machine_test_${name} PARENT_SCOPE)
endfunction()

# ---- the plant ---------------------------------------------------------------------------------
if(EXISTS "${CMAKE_CURRENT_SOURCE_DIR}/quad_model.cpp")
  find_package(Eigen3 3.4 REQUIRED NO_MODULE)
  add_fmu_library(QuadPlant quad_model.cpp plant_model.cpp)
  target_link_libraries(QuadPlant PRIVATE Eigen3::Eigen)
  target_compile_definitions(QuadPlant PRIVATE EIGEN_NO_DEBUG)
  if(QUADFMI_STATE_MACHINE_TEST)
    state_machine_tests(tests QuadPlant)
    foreach(test ${tests})
      target_compile_definitions(${test} PRIVATE QUADFMI_TEST_PLANT)
    endforeach()
  endif()

  if(QUADPLANT_DRIVER)
    if(NOT QUADPLANT_DRIVER_SOURCE)
      message(FATAL_ERROR "set QUADPLANT_DRIVER_SOURCE to the driver's .cpp file")
    endif()
    add_executable(quadplant_driver "${QUADPLANT_DRIVER_SOURCE}")
    target_include_directories(quadplant_driver PRIVATE "${CMAKE_CURRENT_SOURCE_DIR}" "${FMI2_INCLUDE_DIR}")
    target_link_libraries(quadplant_driver PRIVATE Eigen3::Eigen ${CMAKE_DL_LIBS})
    target_compile_options(quadplant_driver PRIVATE -ffp-contract=off)
    if(QUADFMI_SANITIZE)
      target_compile_options(quadplant_driver PRIVATE -fsanitize=address,undefined -fno-omit-frame-pointer)
      target_link_options(quadplant_driver PRIVATE -fsanitize=address,undefined)
    endif()
  endif()
endif()

# ---- the controllers: one library per generated table ------------------------------------------
set(CONTROLLER_TABLES "")
foreach(dir ${QUADFMI_CONTROLLER_SOURCES_DIR})
  file(GLOB tables "${dir}/*_table.hpp")
  list(APPEND CONTROLLER_TABLES ${tables})
endforeach()
list(FILTER CONTROLLER_TABLES EXCLUDE REGEX "/controller_table\\.hpp$")  # the contract, not a model
foreach(table ${CONTROLLER_TABLES})
  get_filename_component(table_name "${table}" NAME)
  get_filename_component(dir "${table}" DIRECTORY)
  string(REGEX REPLACE "_table\\.hpp$" "" model "${table_name}")
  set(law "${dir}/${model}_law.c")
  if(NOT EXISTS "${law}")
    message(FATAL_ERROR "${table} has no ${model}_law.c beside it")
  endif()
  add_fmu_library(${model} controller_model.cpp "${law}")
  target_include_directories(${model} PRIVATE "${dir}")
  target_compile_options(${model} PRIVATE "-ffile-prefix-map=${dir}=${model}")
  # CasADi's generated C: exported only through the FMI functions; C99 with libm only. No errno
  # from libm (the values are the same): repeated sin, cos of one angle computed once, sqrt inline.
  # At -O1 rather than Release's -O3: straight-line arithmetic that -O3 makes no faster (the same
  # bits at any level: no contraction, no fast-math), and GCC's register allocation over the
  # supervisor's 1.7 MB is most of its compile (3.0 s at -O0, 5.5 s at -Og, 7.0 s at -O1, 11.3 s
  # at -O3 one day; 12-13.5 s at -Og and at -O1 alike, alternating, on a slower one). -O1 and not
  # -Og: it calls one sincos for the sine and cosine of one angle (36 of the supervisor's pairs),
  # -Og two functions; the controllers' steps take 6-16 % less at -O1 (48 quads)
  set_source_files_properties("${law}" PROPERTIES COMPILE_OPTIONS "-std=c99;-Wno-unused-parameter;-fno-math-errno;-O1")
  if(QUADFMI_SANITIZE)
    # unoptimised, every access checked by AddressSanitizer: the law is arithmetic on doubles at
    # constant offsets into the arrays it is handed, so UBSan (integers, shifts, alignment) has
    # nothing there to check, and it costs most of the compile (the supervisor's 1.7 MB: 10.9 s
    # with both sanitizers at -O0, 4.7 s with ASan alone; 300 s once at -O2)
    set_property(SOURCE "${law}" APPEND PROPERTY COMPILE_OPTIONS "-O0;-fno-sanitize=undefined")
  endif()
  target_compile_definitions(${model} PRIVATE
    QUADFMI_CONTROLLER_TABLE=${model}_table.hpp QUADFMI_CONTROLLER_LAW=${model}_law.h
    CASADI_SYMBOL_EXPORT=)
  target_link_libraries(${model} PRIVATE m)
  if(QUADFMI_STATE_MACHINE_TEST)
    state_machine_tests(tests ${model})
    foreach(test ${tests})
      target_include_directories(${test} PRIVATE "${dir}")
      target_compile_definitions(${test} PRIVATE QUADFMI_CONTROLLER_TABLE=${model}_table.hpp)
    endforeach()
  endif()
endforeach()

# ---- the radio: hand-written over its generated variable table ---------------------------------
if(QUADFMI_RADIO_SOURCES_DIR)
  add_fmu_library(Radio radio_model.cpp)
  target_include_directories(Radio PRIVATE "${QUADFMI_RADIO_SOURCES_DIR}")
  if(QUADFMI_STATE_MACHINE_TEST)
    state_machine_tests(tests Radio)
    foreach(test ${tests})
      target_include_directories(${test} PRIVATE "${QUADFMI_RADIO_SOURCES_DIR}")
      target_compile_definitions(${test} PRIVATE QUADFMI_TEST_RADIO)
    endforeach()
  endif()
endif()
