#pragma once
// Whether this test binary is built with AddressSanitizer (scripts/sanitize.sh). Sanitizer
// builds run 3-70 times slower, so the tests that repeat one computation many times for a
// statistic run fewer repeats there: the sanitizers look for memory errors and undefined
// behaviour, which the first repeats already exercise. GCC says ASan with __SANITIZE_ADDRESS__,
// clang (the CI's sanitizer build) with __has_feature.

namespace engarde::test {

#if defined(__SANITIZE_ADDRESS__)
inline constexpr bool kSanitized = true;
#elif defined(__has_feature)
#if __has_feature(address_sanitizer)
inline constexpr bool kSanitized = true;
#else
inline constexpr bool kSanitized = false;
#endif
#else
inline constexpr bool kSanitized = false;
#endif

}  // namespace engarde::test
