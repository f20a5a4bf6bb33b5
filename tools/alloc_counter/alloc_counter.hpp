#pragma once
/// @file alloc_counter.hpp
/// @brief Heap allocations of this process, counted by interposing malloc, calloc and realloc
/// (operator new, Eigen's aligned allocations and Ceres all end there). Linked (CMake object
/// library `engarde_alloc_counter`) into the executables that measure allocations: the CLI's
/// `bench` and tests/alloc_rhc_test. Not part of the library: a library must not replace malloc
/// for its users.
///
/// Under AddressSanitizer, which replaces malloc itself, nothing is interposed (ASan would be
/// handed memory it did not allocate): counting() is false and the count stays at zero.
namespace engarde::alloc_counter {

/// @brief True when allocations are counted (false in a sanitizer build).
bool counting();
/// @brief malloc, calloc and realloc calls so far in this process.
unsigned long long count();

}  // namespace engarde::alloc_counter
