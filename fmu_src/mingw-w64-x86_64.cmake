# CMake toolchain file: cross-build the FMU binaries for win64 with Debian's mingw-w64
# (g++-mingw-w64-x86-64). `quadfmi build --platforms linux64,win64` passes it as
# -DCMAKE_TOOLCHAIN_FILE; by hand:
#   cmake -S fmu_src -B build-win64 -DCMAKE_TOOLCHAIN_FILE=fmu_src/mingw-w64-x86_64.cmake ...
# The libraries are then <modelIdentifier>.dll, linked statically (CMakeLists.txt,
# QUADFMI_STATIC_RUNTIME) so that they import only Windows' own DLLs.
set(CMAKE_SYSTEM_NAME Windows)
set(CMAKE_SYSTEM_PROCESSOR x86_64)
set(QUADFMI_MINGW_PREFIX x86_64-w64-mingw32 CACHE STRING "prefix of the mingw-w64 tools")
set(CMAKE_C_COMPILER ${QUADFMI_MINGW_PREFIX}-gcc)
set(CMAKE_CXX_COMPILER ${QUADFMI_MINGW_PREFIX}-g++)
set(CMAKE_RC_COMPILER ${QUADFMI_MINGW_PREFIX}-windres)
set(CMAKE_FIND_ROOT_PATH /usr/${QUADFMI_MINGW_PREFIX})
set(CMAKE_FIND_ROOT_PATH_MODE_PROGRAM NEVER)
set(CMAKE_FIND_ROOT_PATH_MODE_LIBRARY ONLY)
set(CMAKE_FIND_ROOT_PATH_MODE_INCLUDE ONLY)
# Eigen is header-only: its CMake package (the cmeel-eigen wheel) is taken from the host
set(CMAKE_FIND_ROOT_PATH_MODE_PACKAGE BOTH)
