# The master's compiled step loop (quadfmi/master/native/steploop.c, its compiled observer summary.c and near.c, the results'
# CSV text csv.c over Ryu's digits ryu/d2s.c), loaded by
# quadfmi/master/steploop.py with ctypes. Plain C11 + libm and POSIX threads (pool.c); no FMI headers needed (the FMI function types are declared in
# the source).
cmake_minimum_required(VERSION 3.16)
project(quadfmi_steploop LANGUAGES C)
if(NOT CMAKE_BUILD_TYPE)
  set(CMAKE_BUILD_TYPE Release)
endif()
add_library(quadfmi_steploop SHARED steploop.c summary.c near.c pool.c csv.c ryu/d2s.c)
target_include_directories(quadfmi_steploop PRIVATE ${CMAKE_CURRENT_SOURCE_DIR})
find_package(Threads REQUIRED)
set_target_properties(quadfmi_steploop PROPERTIES C_STANDARD 11 C_STANDARD_REQUIRED ON
  C_VISIBILITY_PRESET default)
target_compile_options(quadfmi_steploop PRIVATE -Wall -Wextra -ffp-contract=off
  "-ffile-prefix-map=${CMAKE_CURRENT_SOURCE_DIR}=native")   # no build folder in the library
target_compile_definitions(quadfmi_steploop PRIVATE _POSIX_C_SOURCE=200809L)
target_link_libraries(quadfmi_steploop PRIVATE m Threads::Threads)
