# dualgrid — the two commands of the quick start are `make demo` and `make test`.
# Both install missing Debian packages (scripts/install-deps.sh), configure and build first.
#
#   make demo        build, then run the main job on an embedded default
#   make test        build, then run every test with ctest
#   make build       configure + build only (BUILD_DIR, BUILD_TYPE, DG_WERROR, JOBS overridable)
#   make test-asan   build with ASan + UBSan (DG_ASAN=ON) in build-asan, run the unit tests there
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
FUZZ_SECONDS ?= 30

# ccache: rewrite absolute paths under the checkout, so fresh clones (CI) hit the cache.
export CCACHE_BASEDIR := $(CURDIR)

SOURCES := $(shell git ls-files '*.cc' '*.h' 2>/dev/null || find core io tracking mapping optimization eval app bench tests -name '*.cc' -o -name '*.h')

.PHONY: all deps configure build test test-asan fuzz demo format clean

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

fuzz:
	@scripts/fuzz.sh $(FUZZ_SECONDS)

demo: build
	@scripts/demo.sh $(BUILD_DIR)

format:
	clang-format -i $(SOURCES)

clean:
	rm -rf $(BUILD_DIR)
