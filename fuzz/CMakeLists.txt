# libFuzzer targets (clang only), built by scripts/fuzz.sh into build-fuzz/:
#   scenario_fuzzer  load_scenario_text on arbitrary bytes: only ScenarioError may come out.
#   frames_fuzzer    arbitrary bytes as a sequence of Frames into both estimators: no crash,
#                    every estimate finite.
# The library itself is compiled with -fsanitize=fuzzer-no-link (coverage) plus ASan and UBSan
# through the flags scripts/fuzz.sh passes; the targets add libFuzzer's main.
if(NOT CMAKE_CXX_COMPILER_ID MATCHES "Clang")
  message(FATAL_ERROR "ENGARDE_BUILD_FUZZERS needs clang (CMAKE_CXX_COMPILER=clang++)")
endif()

foreach(name scenario_fuzzer frames_fuzzer)
  add_executable(${name} ${name}.cpp)
  target_link_libraries(${name} PRIVATE engarde::engarde)
  target_compile_options(${name} PRIVATE -fsanitize=fuzzer,address,undefined)
  target_link_options(${name} PRIVATE -fsanitize=fuzzer,address,undefined)
  set_target_properties(${name} PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR})
endforeach()
