# firmware/fuzz - the firmware's input path on the host under libFuzzer (see README.md).
#   make -C firmware/fuzz          build ../../build/fuzz/fuzz_input (clang, libFuzzer, ASan, UBSan)
#   make -C firmware/fuzz run      benchmark: RUNS (1,000,000) executions from the seed corpus, SEED 1
#   make -C firmware/fuzz replay   every file of corpus/ once
#   make -C firmware/fuzz corpus   regenerate corpus/ (gen_corpus.py, pymavlink and the dialect)
#   make -C firmware/fuzz clean
# Needs Debian's clang-14 and libclang-rt-14-dev (libFuzzer and the sanitizer runtimes).

TOP         := $(abspath ../..)
BUILD       ?= $(TOP)/build/fuzz
PYTHON      ?= $(if $(wildcard $(TOP)/.venv/bin/python),$(TOP)/.venv/bin/python,python3)
MAVLINK_DIR := $(TOP)/build/protocol/c
MAVLINK_STAMP := $(MAVLINK_DIR)/.fingerprint
CC          := $(firstword $(shell command -v clang-14 clang 2>/dev/null) clang-14)
CXX         := $(firstword $(shell command -v clang++-14 clang++ 2>/dev/null) clang++-14)
BAUD        ?= 115200
RUNS        ?= 1000000
SEED        ?= 1
FUZZ_FLAGS  ?=

SANITIZE := -fsanitize=fuzzer,address,undefined -fno-sanitize-recover=undefined
# The firmware's code is instrumented for libFuzzer's coverage; the stand-ins and the checks
# only for the sanitizers (their branches are no coverage worth steering by, and cost time).
UNCOVERED := -fsanitize=address,undefined -fno-sanitize-recover=undefined
FLAGS    := -g -O1 -ffp-contract=off -Wall -Wextra -Werror -MMD -MP \
            -DBALANCEBOT_BAUD=$(BAUD)UL -I$(BUILD) -Ihost -I../src -I../core -isystem $(MAVLINK_DIR)
C_FLAGS   := $(FLAGS) -std=gnu11
CXX_FLAGS := $(FLAGS) -std=gnu++11 -fno-exceptions
FIRMWARE  := -include host/fw_ram.h   # the firmware's variables: its RAM, reset at boot
LDFLAGS   := $(SANITIZE) -Wl,--wrap=balance_step -Wl,--wrap=pid_step -lm

# Shipped code, compiled as it is; the host stand-ins that run in the firmware's RAM (the
# host backend of hal.h, the UART's transmitter, the RX interrupt's fast path); the checks
# and the driver.
SHIPPED_C   := $(filter-out ../core/core_abi.c,$(wildcard ../core/*.c)) ../src/crc_table.c
SHIPPED_CXX := $(addprefix ../src/,app.cpp mode_hil.cpp mode_normal.cpp param_store.cpp replies.cpp streams.cpp telemetry.cpp \
                 link.cpp link_rx.cpp)
STANDIN_CXX := hal_host.cpp uart_host.cpp link_host.cpp
HARNESS     := host.c checks.c fuzz_target.cpp

obj = $(addprefix $(BUILD)/obj/,$(notdir $(addsuffix .o,$(1))))
SHIPPED_OBJ  := $(call obj,$(SHIPPED_C) $(SHIPPED_CXX))
FIRMWARE_OBJ := $(SHIPPED_OBJ) $(call obj,$(STANDIN_CXX))
HARNESS_OBJ  := $(call obj,$(HARNESS))
FUZZER := $(BUILD)/fuzz_input

vpath %.c ../core ../src .
vpath %.cpp ../src .

.PHONY: all run replay corpus clean check-tools
all: $(FUZZER)

check-tools:
	@command -v $(CC) >/dev/null || { echo "clang not found: apt-get install clang-14 libclang-rt-14-dev" >&2; exit 1; }

$(MAVLINK_STAMP): $(TOP)/protocol/balancebot.xml $(TOP)/protocol/build.py
	PYTHONPATH=$(TOP) $(PYTHON) -m protocol c $(MAVLINK_DIR) >/dev/null
	@touch $@

SAN_FLAGS := $(UNCOVERED)
$(SHIPPED_OBJ): SAN_FLAGS := $(SANITIZE)
$(FIRMWARE_OBJ): FLAGS_EXTRA := $(FIRMWARE)

$(BUILD)/obj/%.c.o: %.c $(MAVLINK_STAMP) | check-tools
	@mkdir -p $(dir $@)
	$(CC) $(SAN_FLAGS) $(C_FLAGS) $(FLAGS_EXTRA) -c $< -o $@

.PHONY: FORCE
$(BUILD)/build_id.h: FORCE    # the firmware's identity, as the AVR build writes it
	@$(PYTHON) ../tools/build_id.py $@

$(BUILD)/obj/%.cpp.o: %.cpp $(MAVLINK_STAMP) | check-tools $(BUILD)/build_id.h
	@mkdir -p $(dir $@)
	$(CXX) $(SAN_FLAGS) $(CXX_FLAGS) $(FLAGS_EXTRA) -c $< -o $@

$(FUZZER): $(FIRMWARE_OBJ) $(HARNESS_OBJ)
	$(CXX) -o $@ $^ $(LDFLAGS)

# A fresh output corpus each time, so that the figures do not depend on an earlier run.
run: $(FUZZER)
	rm -rf $(BUILD)/run-corpus && mkdir -p $(BUILD)/run-corpus $(BUILD)/artifacts
	$(FUZZER) $(BUILD)/run-corpus corpus -runs=$(RUNS) -seed=$(SEED) -print_final_stats=1 \
	    -artifact_prefix=$(BUILD)/artifacts/ $(FUZZ_FLAGS)

replay: $(FUZZER)
	$(FUZZER) $(FUZZ_FLAGS) corpus/*

corpus:
	PYTHONPATH=$(TOP) $(PYTHON) gen_corpus.py corpus

clean:
	rm -rf $(BUILD)

-include $(FIRMWARE_OBJ:.o=.d) $(HARNESS_OBJ:.o=.d)
