# dualgrid — the two commands of the quick start are `make demo` and `make test`.
# Both install missing Debian packages (scripts/install-deps.sh), configure and build first.
#
#   make demo        build, then run the main job on an embedded default
#   make test        build, then run every test with ctest
#   make build       configure + build only (BUILD_DIR, BUILD_TYPE, DG_WERROR, JOBS overridable)
#   make test-asan   build with ASan + UBSan (DG_ASAN=ON) in build-asan, run the unit tests there
#   make test-tsan   build with ThreadSanitizer (DG_TSAN=ON) in build-tsan, run the threaded tests
#   make fuzz        build the libFuzzer targets (clang-14) in build-fuzz, run each FUZZ_SECONDS
#   make format      clang-format every C++ file of the project
#   make clean       remove the build folder

BUILD_DIR ?= build
BUILD_TYPE ?= Release
DG_WERROR ?= OFF
JOBS ?= $(shell nproc)
CMAKE_ARGS ?=
CTEST_ARGS ?=
ASAN_BUILD_DIR ?= build-asan
# Targets of the sanitizer build (default all); ctest then runs the tests of the executables built.
ASAN_TARGETS ?= all
# ctest -E regex of tests left out of the sanitizer run (docs/reliability.md says why).
ASAN_CTEST_EXCLUDE ?=
TSAN_BUILD_DIR ?= build-tsan
# The executables the threaded tests need: the pipeline, queue, keyframe-store and CLI tests, the
# BA abort test, and the dualgrid binary the CLI tests start (it is TSan-built too).
TSAN_TARGETS ?= dg_app_tests dg_optimization_tests dualgrid
# ctest -R regex: every test that starts threads (docs/reliability.md "Sanitizer builds"). A new
# test that starts std::threads or a Pipeline belongs here.
TSAN_CTEST_REGEX ?= ^(BoundedQueue|Pipeline|PipelineFinalMap|RunCliRealData)\.|^RunCli\.(SyntheticRoom|Sigint)|^KeyframeStoreTest\.Concurrent|^OptimizationBa\.AbortFlag
# ctest -E regex of threaded tests left out (none here; CI leaves out the slow CLI runs whose
# threads the in-process tests cover, .ci/run).
TSAN_CTEST_EXCLUDE ?=
FUZZ_SECONDS ?= 30

# ccache: rewrite absolute paths under the checkout, so fresh clones (CI) hit the cache.
export CCACHE_BASEDIR := $(CURDIR)

SOURCES := $(shell git ls-files '*.cc' '*.h' 2>/dev/null || find core io tracking mapping optimization eval app bench tests -name '*.cc' -o -name '*.h')

.PHONY: all deps configure build test test-asan test-tsan fuzz demo format clean

all: build

deps:
	@scripts/install-deps.sh

configure: deps
	cmake -S . -B $(BUILD_DIR) -DCMAKE_BUILD_TYPE=$(BUILD_TYPE) -DDG_WERROR=$(DG_WERROR) $(CMAKE_ARGS)

build: configure
	cmake --build $(BUILD_DIR) -j $(JOBS)

test: build
	cd $(BUILD_DIR) && ctest --output-on-failure -j $(JOBS) $(CTEST_ARGS)

# Sanitizers abort on the first report (UBSan included), so a finding fails the test. Warnings
# are not errors here: with -fsanitize GCC 12 reports false -Wmaybe-uninitialized inside
# libstdc++'s <regex>; `make test DG_WERROR=ON` enforces warnings on the same sources.
test-asan: deps
	cmake -S . -B $(ASAN_BUILD_DIR) -DCMAKE_BUILD_TYPE=$(BUILD_TYPE) -DDG_WERROR=OFF -DDG_ASAN=ON $(CMAKE_ARGS)
	cmake --build $(ASAN_BUILD_DIR) -j $(JOBS) --target $(ASAN_TARGETS)
	cd $(ASAN_BUILD_DIR) && \
	  ASAN_OPTIONS=abort_on_error=0:detect_leaks=1:strict_string_checks=1 \
	  UBSAN_OPTIONS=print_stacktrace=1:halt_on_error=1 \
	  ctest --output-on-failure -j $(JOBS) -E '_NOT_BUILT$(if $(ASAN_CTEST_EXCLUDE),|$(ASAN_CTEST_EXCLUDE))' $(CTEST_ARGS)

# ThreadSanitizer: the first report aborts the process (exit 66), in the test executables and in
# the dualgrid binary the CLI tests start (the environment is inherited), so a race fails the test.
# tests/tsan.supp names GDAL-internal frames only. OMP_THREAD_LIMIT=1: CHOLMOD (BA's sparse
# solver) hands work to an OpenMP team of its own size (num_threads, so OMP_NUM_THREADS alone is
# ignored) through libgomp's uninstrumented barriers, which TSan reports as races on CHOLMOD's
# buffers; TBB is serial in this build for the same reason (app/tsan_serial_tbb.cc).
test-tsan: deps
	cmake -S . -B $(TSAN_BUILD_DIR) -DCMAKE_BUILD_TYPE=$(BUILD_TYPE) -DDG_WERROR=OFF -DDG_TSAN=ON $(CMAKE_ARGS)
	cmake --build $(TSAN_BUILD_DIR) -j $(JOBS) --target $(TSAN_TARGETS)
	cd $(TSAN_BUILD_DIR) && \
	  TSAN_OPTIONS="halt_on_error=1 second_deadlock_stack=1 history_size=4 suppressions=$(CURDIR)/tests/tsan.supp" \
	  OMP_NUM_THREADS=1 OMP_THREAD_LIMIT=1 \
	  ctest --output-on-failure -j $(JOBS) -R '$(TSAN_CTEST_REGEX)' $(if $(TSAN_CTEST_EXCLUDE),-E '$(TSAN_CTEST_EXCLUDE)') $(CTEST_ARGS)

fuzz:
	@scripts/fuzz.sh $(FUZZ_SECONDS)

demo: build
	@scripts/demo.sh $(BUILD_DIR)

format:
	clang-format -i $(SOURCES)

clean:
	rm -rf $(BUILD_DIR)
