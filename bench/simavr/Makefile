# bench/simavr: the simavr harness (host) and the AVR test program for its tests.
#
#   make              harness + test firmware, into build/
#   make harness      build/balancebot-simavr only
#   make testfw       build/uart_test*.elf only
#
# Needs Debian 12's simavr, libsimavr-dev, gcc-avr, avr-libc, gcc and make (libelf1
# comes with libsimavr2). simavr.pc says "Requires.private: libelf" and Debian ships
# no libelf.pc (libelf-dev is not installed), so `pkg-config --cflags simavr` fails: the
# flags are spelled out here instead. libsimavr.so.2 records its own NEEDED libelf.so.1;
# -l:libelf.so.1 names that runtime file explicitly for the link (there is no
# unversioned libelf.so without libelf-dev). `ldd build/balancebot-simavr` shows both.

BUILD      := build
ifeq ($(origin CC),default)
CC         := gcc
endif
CFLAGS     ?= -O2 -g
CFLAGS     += -Wall -Wextra -std=gnu11
SIMAVR_INC := /usr/include/simavr
CPPFLAGS   += -I$(SIMAVR_INC)
LDLIBS     += -lsimavr -l:libelf.so.1

AVR_CC     := avr-gcc
AVR_MCU    := atmega328p
AVR_CFLAGS := -mmcu=$(AVR_MCU) -DF_CPU=16000000UL -Os -Wall -Wextra -std=gnu11

HARNESS    := $(BUILD)/balancebot-simavr
SOURCES    := harness.c ptylink.c avrstats.c bytequeue.c atomicfile.c imu_i2c.c sensorlink.c
OBJECTS    := $(SOURCES:%.c=$(BUILD)/%.o)
TESTFW     := $(BUILD)/uart_test.elf $(BUILD)/uart_test_115200.elf $(BUILD)/uart_test_bootburst.elf

.PHONY: all harness testfw clean check-deps
all: harness testfw
harness: $(HARNESS)
testfw: $(TESTFW)

check-deps:
	@test -f $(SIMAVR_INC)/sim_avr.h || { echo "missing $(SIMAVR_INC)/sim_avr.h: apt-get install libsimavr-dev" >&2; exit 1; }
	@ls /usr/lib/*/libsimavr.so >/dev/null 2>&1 || { echo "missing libsimavr.so: apt-get install libsimavr-dev" >&2; exit 1; }
	@ls /usr/lib/*/libelf.so.1 /lib/*/libelf.so.1 >/dev/null 2>&1 || { echo "missing libelf.so.1: apt-get install libelf1" >&2; exit 1; }

$(BUILD):
	mkdir -p $@

$(BUILD)/%.o: %.c $(wildcard *.h) Makefile | $(BUILD) check-deps
	$(CC) $(CPPFLAGS) $(CFLAGS) -c -o $@ $<

$(HARNESS): $(OBJECTS)
	$(CC) $(LDFLAGS) -o $@ $^ $(LDLIBS)

$(BUILD)/uart_test.elf: testfw/uart_test.c Makefile | $(BUILD)
	$(AVR_CC) $(AVR_CFLAGS) -DBAUD=1000000UL -o $@ $<

$(BUILD)/uart_test_115200.elf: testfw/uart_test.c Makefile | $(BUILD)
	$(AVR_CC) $(AVR_CFLAGS) -DBAUD=115200UL -o $@ $<

$(BUILD)/uart_test_bootburst.elf: testfw/uart_test.c Makefile | $(BUILD)
	$(AVR_CC) $(AVR_CFLAGS) -DBAUD=1000000UL -DBOOT_BURST_BYTES=5000 -o $@ $<

clean:
	rm -rf $(BUILD)
