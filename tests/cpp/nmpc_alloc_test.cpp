// Hot-path allocation check: counts heap allocations made by Nmpc::solve after construction.
// glibc only (malloc is interposed in this test binary and forwarded to __libc_malloc).
#include <doctest.h>

#include <cmath>
#include <cstddef>

#include "nova/control/nmpc.hpp"

#if defined(__GLIBC__) && !defined(__SANITIZE_ADDRESS__)
#define NOVA_COUNT_ALLOCS 1
extern "C" void* __libc_malloc(std::size_t);
extern "C" void* __libc_calloc(std::size_t, std::size_t);
extern "C" void* __libc_realloc(void*, std::size_t);
namespace {
bool g_counting = false;
long g_allocations = 0;
}  // namespace
extern "C" void* malloc(std::size_t n) {
  if (g_counting) ++g_allocations;
  return __libc_malloc(n);
}
extern "C" void* calloc(std::size_t a, std::size_t b) {
  if (g_counting) ++g_allocations;
  return __libc_calloc(a, b);
}
extern "C" void* realloc(void* p, std::size_t n) {
  if (g_counting) ++g_allocations;
  return __libc_realloc(p, n);
}
#endif

using namespace nova::control;

TEST_CASE("Nmpc::solve and the reference generator do not allocate after construction") {
#ifdef NOVA_COUNT_ALLOCS
  NmpcSettings s;
  s.max_iterations = 3;
  Nmpc mpc(s);
  ReferenceSettings rs;
  ReferenceGenerator gen(rs);
  StateVec x = StateVec::Zero();
  x.segment<3>(kIp) << 12.0, 2.0, 1.0;
  x[kIq] = 1.0;
  PointsT obs(10, 3);
  for (int i = 0; i < 10; ++i) obs.row(i) << 9.0, 1.0 + 0.2 * i, 0.5;
  const Eigen::Ref<const PointsT> obs_ref(obs);
  // first call outside the count (lazy one-time initialisation in the C++ runtime, if any)
  mpc.solve(x, gen.generate(x.segment<3>(kIp), x.segment<4>(kIq), std::nan(""), 0.0), obs_ref);
  long before = 0, after = 0;
  for (int i = 1; i < 30; ++i) {
    g_counting = true;
    before = g_allocations;
    const RefMatrix& ref = gen.generate(x.segment<3>(kIp), x.segment<4>(kIq), std::nan(""), 0.02 * i);
    const NmpcResult& r = mpc.solve(x, ref, obs_ref);
    after = g_allocations;
    g_counting = false;
    REQUIRE(r.ok);
    CHECK(after - before == 0);
    x = rk4_step(x, r.u0, 0.02, s.model);
    x.segment<4>(kIq).normalize();
  }
  // the counter itself works
  g_counting = true;
  before = g_allocations;
  Eigen::VectorXd v(100);
  after = g_allocations;
  g_counting = false;
  CHECK(after - before == 1);
  (void)v;
#endif
}
