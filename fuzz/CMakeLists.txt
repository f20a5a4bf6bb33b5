# libFuzzer targets (clang only), built in the sanitizer tree build-asan/ by scripts/sanitize.sh:
#   scenario_fuzzer  load_scenario_text on arbitrary bytes: only ScenarioError may come out.
#   frames_fuzzer    arbitrary bytes as a sequence of Frames into both estimators: no crash,
#                    every estimate finite.
# The tree is compiled with ASan and UBSan (ENGARDE_SANITIZE); the targets add libFuzzer's main.
if(NOT CMAKE_CXX_COMPILER_ID MATCHES "Clang")
  message(FATAL_ERROR "ENGARDE_BUILD_FUZZERS needs clang (CMAKE_CXX_COMPILER=clang++)")
endif()

# libFuzzer's coverage instrumentation on the library sources the targets exercise (the model,
# the scenario loader, the estimators), leaving out Eigen's templates (coverage_ignorelist.txt
# says why). The rest of the library, which the tests in the same tree run for minutes, stays
# uninstrumented: its comparisons would each call a coverage hook that nothing reads.
file(GLOB ENGARDE_FUZZED_SOURCES CONFIGURE_DEPENDS
  ${PROJECT_SOURCE_DIR}/src/model/*.cpp ${PROJECT_SOURCE_DIR}/src/estimation/*.cpp
  ${PROJECT_SOURCE_DIR}/src/io/scenario.cpp)
# (APPEND: the top-level CMakeLists.txt gives some of them -O2.)
set_property(SOURCE ${ENGARDE_FUZZED_SOURCES} TARGET_DIRECTORY engarde APPEND PROPERTY
  COMPILE_OPTIONS "-fsanitize=fuzzer-no-link;-fsanitize-coverage-ignorelist=${CMAKE_CURRENT_SOURCE_DIR}/coverage_ignorelist.txt")

foreach(name scenario_fuzzer frames_fuzzer)
  add_executable(${name} ${name}.cpp)
  target_link_libraries(${name} PRIVATE engarde::engarde)
  target_compile_options(${name} PRIVATE -fsanitize=fuzzer,address,undefined)
  target_link_options(${name} PRIVATE -fsanitize=fuzzer,address,undefined)
  set_target_properties(${name} PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR})
endforeach()
