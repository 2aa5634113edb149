# Builds the OMPL reference harness into <repo>/target/ompl/ (never into the source tree).
# Needs Debian's libompl-dev (OMPL 1.5) and nlohmann-json3-dev: run scripts/ompl/setup first.
HERE := $(dir $(abspath $(lastword $(MAKEFILE_LIST))))
REPO := $(abspath $(HERE)/../..)
OUT  := $(REPO)/target/ompl
CXX  ?= g++
OMPL_INC ?= $(firstword $(wildcard /usr/include/ompl-1.*))
CXXFLAGS ?= -O2 -march=native -DNDEBUG
CXXFLAGS += -std=c++17 -Wall -Wextra -Wno-unused-parameter -isystem $(OMPL_INC) -isystem /usr/include/eigen3
LDLIBS   := -lompl -lpthread

$(OUT)/ompl_harness: $(HERE)harness.cpp $(HERE)Makefile
	@test -n "$(OMPL_INC)" || { echo "OMPL headers not found under /usr/include/ompl-1.*: run scripts/ompl/setup" >&2; exit 1; }
	@mkdir -p $(OUT)
	$(CXX) $(CXXFLAGS) -o $@ $(HERE)harness.cpp $(LDLIBS)

.PHONY: clean
clean:
	rm -f $(OUT)/ompl_harness
