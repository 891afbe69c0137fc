// Linked into every executable of a ThreadSanitizer build only (DG_TSAN, app/CMakeLists.txt,
// tests/CMakeLists.txt; docs/reliability.md "Sanitizer builds"): TBB runs each parallel algorithm
// on the thread that calls it, without worker threads.
//
// Why: Debian's libtbb is not built with -fsanitize=thread. A task travels from the thread that
// starts a parallel_for to a TBB worker, and its completion back, through atomics inside libtbb
// that TSan never sees, so every task body (our integrators, OpenVDB's mesher, the synthetic
// renderer) is reported as racing with the thread that started it: 633 reports in the first
// four pipeline tests on 2026-12-14, all of that kind. Suppressing them would have to name the
// frames every task body runs under (tbb::detail::d1::start_for::execute), which would hide a
// real race of a pipeline thread with any code inside a parallel loop. With one TBB thread, each
// access made by a task body happens on the std::thread that called the algorithm, and TSan checks
// what the pipeline threads share (grids handed over in the swap, queues, the keyframe store,
// counters) through the mutexes and atomics it does see. What this leaves unchecked: races
// between the tasks of one parallel loop (each writes its own blocks / rows by construction).

#include <tbb/global_control.h>

#if !defined(__SANITIZE_THREAD__)
#error "app/tsan_serial_tbb.cc belongs to DG_TSAN builds only"
#endif

namespace {
// Constructed before main, destroyed after it; the most restrictive global_control wins, so a
// `threads` setting of `dualgrid run` cannot raise it.
const tbb::global_control g_serial_tbb(tbb::global_control::max_allowed_parallelism, 1);
}  // namespace
