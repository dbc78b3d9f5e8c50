# bench/simavr: the simavr harness (host) and the AVR test program for its tests.
#
#   make              harness + test firmware, into build/
#   make harness      build/balancebot-simavr only
#   make testfw       build/uart_test*.elf only
#   make optiboot     build/optiboot_atmega328.hex: a Nano's bootloader for --bootloader
#                     (and build/optiboot_atmega168.hex, the same for an ATmega168)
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
SOURCES    := harness.c ptylink.c avrstats.c bytequeue.c atomicfile.c imu_i2c.c sensorlink.c ihex.c usbsysfs.c
OBJECTS    := $(SOURCES:%.c=$(BUILD)/%.o)
TESTFW     := $(BUILD)/uart_test.elf $(BUILD)/uart_test_115200.elf $(BUILD)/uart_test_bootburst.elf

# optiboot 4.4, the Nano's bootloader, from the source Debian's arduino-core-avr ships. Its own
# hex there is avr-gcc 5.4's build with the Makefile's flags: 532 bytes, which runs past the
# 512-byte boot section (the version word at 0x7FFE lands on code) and past the end of the
# flash, so it fits no ATmega328P. These flags (the Makefile's atmega328 target, plus five that
# keep gcc 5.4 from inlining and hoisting) give 494 bytes; the link fails if it grows past 0x7FFE.
OPTIBOOT_SRC   := /usr/share/arduino/hardware/arduino/avr/bootloaders/optiboot
OPTIBOOT       := $(BUILD)/optiboot_atmega328.hex
OPTIBOOT_168   := $(BUILD)/optiboot_atmega168.hex
OPTIBOOT_FLAGS := -DF_CPU=16000000L -DBAUD_RATE=115200 -DLED_START_FLASHES=3 \
		  -Os -fno-inline-small-functions -fno-split-wide-types -mrelax -fno-caller-saves \
		  -fno-tree-loop-optimize -fno-move-loop-invariants -fno-jump-tables -fno-inline \
		  -nostartfiles -nostdlib -Wl,--relax -Wl,--gc-sections -Wl,-u,optiboot_version

# $(call build_optiboot,MCU,BOOT_START,VERSION_WORD): optiboot for MCU, its code from BOOT_START
# (the last 512 bytes of the flash) up to the version word in the flash's last two bytes.
# The ATmega168's (a Nano of another chip) is what tests/board use to show a chip that is not
# the ATmega328P the firmware is built for.
define build_optiboot
	@test -f $< || { echo "missing $<: apt-get install arduino-core-avr" >&2; exit 1; }
	$(AVR_CC) -mmcu=$(1) $(OPTIBOOT_FLAGS) -Wl,--section-start=.text=$(2) -Wl,--section-start=.version=$(3) \
	  -I$(OPTIBOOT_SRC) -o $(BUILD)/optiboot_$(1).elf $<
	@end=$$(avr-size -A $(BUILD)/optiboot_$(1).elf | awk '$$1 == ".text" {print $$2 + $$3}'); \
	  test "$$end" -le $$(($(3))) || { echo "optiboot's code ends at $$end, over its version word at $(3)" >&2; exit 1; }
	avr-objcopy -j .text -j .version --set-section-flags .version=alloc,load -O ihex $(BUILD)/optiboot_$(1).elf $@
endef

.PHONY: all harness testfw optiboot clean check-deps
all: harness testfw
harness: $(HARNESS)
testfw: $(TESTFW)
optiboot: $(OPTIBOOT) $(OPTIBOOT_168)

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

$(OPTIBOOT): $(OPTIBOOT_SRC)/optiboot.c Makefile | $(BUILD)
	$(call build_optiboot,atmega328p,0x7e00,0x7ffe)

$(OPTIBOOT_168): $(OPTIBOOT_SRC)/optiboot.c Makefile | $(BUILD)
	$(call build_optiboot,atmega168,0x3e00,0x3ffe)

clean:
	rm -rf $(BUILD)
