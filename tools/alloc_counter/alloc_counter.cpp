#include "alloc_counter.hpp"

#include <cstddef>

// GCC defines __SANITIZE_ADDRESS__; clang answers __has_feature(address_sanitizer).
#if defined(__SANITIZE_ADDRESS__)
#define ENGARDE_ASAN 1
#elif defined(__has_feature)
#if __has_feature(address_sanitizer)
#define ENGARDE_ASAN 1
#endif
#endif

namespace {
unsigned long long g_allocations = 0;
}

namespace engarde::alloc_counter {
unsigned long long count() { return g_allocations; }
#if defined(ENGARDE_ASAN)
bool counting() { return false; }
#else
bool counting() { return true; }
#endif
}  // namespace engarde::alloc_counter

#if !defined(ENGARDE_ASAN)
// Why our own: no library counts allocations without a custom allocator in every container;
// glibc's __libc_* entry points let us count and forward.
extern "C" {
void* __libc_malloc(std::size_t);
void* __libc_calloc(std::size_t, std::size_t);
void* __libc_realloc(void*, std::size_t);
void* malloc(std::size_t n) {
  ++g_allocations;
  return __libc_malloc(n);
}
void* calloc(std::size_t n, std::size_t s) {
  ++g_allocations;
  return __libc_calloc(n, s);
}
void* realloc(void* p, std::size_t n) {
  ++g_allocations;
  return __libc_realloc(p, n);
}
}
#endif
