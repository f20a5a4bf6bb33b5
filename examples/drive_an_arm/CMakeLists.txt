# A program of your own that links engarde: copy this folder. Against an installed engarde
# (cmake --install build --prefix PREFIX):
#   cmake -S examples/drive_an_arm -B build-arm -DCMAKE_PREFIX_PATH=PREFIX && cmake --build build-arm
# engarde's own build also builds it (and tests it), against the library in its tree.
cmake_minimum_required(VERSION 3.25)
project(drive_an_arm LANGUAGES CXX)

if(NOT TARGET engarde::engarde)
  find_package(engarde 0.1 REQUIRED)
endif()

add_executable(drive_an_arm drive_an_arm.cpp)
target_compile_features(drive_an_arm PRIVATE cxx_std_20)
target_link_libraries(drive_an_arm PRIVATE engarde::engarde)
