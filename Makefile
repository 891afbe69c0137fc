# dualgrid — the two commands of the quick start are `make demo` and `make test`.
# Both install missing Debian packages (scripts/install-deps.sh), configure and build first.
#
#   make demo        build, then run the main job on an embedded default
#   make test        build, then run every test with ctest
#   make build       configure + build only (BUILD_DIR, BUILD_TYPE, DG_WERROR, JOBS overridable)
#   make format      clang-format every C++ file of the project
#   make clean       remove the build folder

BUILD_DIR ?= build
BUILD_TYPE ?= Release
DG_WERROR ?= OFF
JOBS ?= $(shell nproc)
CMAKE_ARGS ?=
CTEST_ARGS ?=

# ccache: rewrite absolute paths under the checkout, so fresh clones (CI) hit the cache.
export CCACHE_BASEDIR := $(CURDIR)

SOURCES := $(shell git ls-files '*.cc' '*.h' 2>/dev/null || find core io tracking mapping optimization eval app bench tests -name '*.cc' -o -name '*.h')

.PHONY: all deps configure build test demo format clean

all: build

deps:
	@scripts/install-deps.sh

configure: deps
	cmake -S . -B $(BUILD_DIR) -DCMAKE_BUILD_TYPE=$(BUILD_TYPE) -DDG_WERROR=$(DG_WERROR) $(CMAKE_ARGS)

build: configure
	cmake --build $(BUILD_DIR) -j $(JOBS)

test: build
	cd $(BUILD_DIR) && ctest --output-on-failure -j $(JOBS) $(CTEST_ARGS)

demo: build
	@scripts/demo.sh $(BUILD_DIR)

format:
	clang-format -i $(SOURCES)

clean:
	rm -rf $(BUILD_DIR)
