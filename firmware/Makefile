# balancebot firmware: Arduino Nano (ATmega328P, 16 MHz).
#
#   make                 build build/firmware/baud1000000/balancebot.{elf,hex} and print avr-size
#   make BAUD=115200     the same at another UART baud rate (own build directory)
#   make sim             run it in simavr with its UART on a pty (see the README)
#   make host            the pure-logic core as a host shared library, for the unit tests
#   make clean
#
# Needs Debian's gcc-avr, avr-libc and arduino-core-avr; the MAVLink C headers are
# generated from ../protocol/balancebot.xml with pymavlink's mavgen (not committed).

BAUD        ?= 1000000
MCU         ?= atmega328p
F_CPU       ?= 16000000UL
TOP         := $(abspath ..)
BUILD       ?= $(TOP)/build/firmware/baud$(BAUD)
PYTHON      ?= $(if $(wildcard $(TOP)/.venv/bin/python),$(TOP)/.venv/bin/python,python3)
ARDUINO_DIR ?= /usr/share/arduino/hardware/arduino/avr
MAVLINK_DIR := $(TOP)/build/protocol/c

CORE_DIR    := $(ARDUINO_DIR)/cores/arduino
VARIANT_DIR := $(ARDUINO_DIR)/variants/eightanaloginputs

CC      := avr-gcc
CXX     := avr-g++
AR      := avr-gcc-ar
OBJCOPY := avr-objcopy
SIZE    := avr-size

ARCH_FLAGS := -mmcu=$(MCU) -DF_CPU=$(F_CPU) -DARDUINO=10807 -DARDUINO_AVR_NANO -DARDUINO_ARCH_AVR
# -mcall-prologues: functions save and restore registers through one shared routine,
# less flash for a few cycles per call (docs/performance.md has both).
COMMON     := $(ARCH_FLAGS) -Os -mcall-prologues -g -flto -ffunction-sections -fdata-sections -MMD -MP \
              -I$(CORE_DIR) -I$(VARIANT_DIR)
# WString.cpp needs DECIMAL_DIG, which avr-libc's float.h lacks.
ARDUINO_FLAGS := $(COMMON) -w -DDECIMAL_DIG=__DECIMAL_DIG__
APP_FLAGS     := $(COMMON) -Wall -Wextra -Werror -DBALANCEBOT_BAUD=$(BAUD)UL -I$(BUILD) \
                 -I$(CURDIR)/src -I$(CURDIR)/core -isystem $(MAVLINK_DIR)
CFLAGS_C   := -std=gnu11
CFLAGS_CXX := -std=gnu++11 -fno-exceptions -fno-threadsafe-statics -fno-rtti
LDFLAGS    := $(ARCH_FLAGS) -Os -mcall-prologues -flto -fuse-linker-plugin -Wl,--gc-sections

ARDUINO_SRC := $(wildcard $(CORE_DIR)/*.c) $(wildcard $(CORE_DIR)/*.cpp)
ARDUINO_SRC := $(filter-out $(CORE_DIR)/main.cpp,$(ARDUINO_SRC))
ARDUINO_OBJ := $(patsubst $(ARDUINO_DIR)/%,$(BUILD)/arduino/%.o,$(ARDUINO_SRC))
APP_SRC     := $(wildcard src/*.c src/*.cpp core/*.c)
APP_OBJ     := $(patsubst %,$(BUILD)/app/%.o,$(APP_SRC))
MAVLINK_STAMP := $(MAVLINK_DIR)/.fingerprint
# The build's identity (git describe and hash, for AUTOPILOT_VERSION), rewritten only when it changes.
BUILD_ID    := $(BUILD)/build_id.h

ELF := $(BUILD)/balancebot.elf
HEX := $(BUILD)/balancebot.hex

.PHONY: all size sim host clean check-tools
all: $(HEX) size

check-tools:
	@command -v $(CC) >/dev/null || { echo "avr-gcc not found: apt-get install gcc-avr avr-libc arduino-core-avr" >&2; exit 1; }
	@test -d $(CORE_DIR) || { echo "Arduino core not found in $(ARDUINO_DIR): apt-get install arduino-core-avr" >&2; exit 1; }

$(MAVLINK_STAMP): $(TOP)/protocol/balancebot.xml $(TOP)/protocol/build.py
	PYTHONPATH=$(TOP) $(PYTHON) -m protocol c $(MAVLINK_DIR) >/dev/null
	@touch $@

$(BUILD)/arduino/%.c.o: $(ARDUINO_DIR)/%.c | check-tools
	@mkdir -p $(dir $@)
	$(CC) $(ARDUINO_FLAGS) $(CFLAGS_C) -c $< -o $@

$(BUILD)/arduino/%.cpp.o: $(ARDUINO_DIR)/%.cpp | check-tools
	@mkdir -p $(dir $@)
	$(CXX) $(ARDUINO_FLAGS) $(CFLAGS_CXX) -c $< -o $@

.PHONY: FORCE
$(BUILD_ID): FORCE
	@$(PYTHON) tools/build_id.py $@

$(BUILD)/app/%.c.o: %.c $(MAVLINK_STAMP) | check-tools $(BUILD_ID)
	@mkdir -p $(dir $@)
	$(CC) $(APP_FLAGS) $(CFLAGS_C) -c $< -o $@

$(BUILD)/app/%.cpp.o: %.cpp $(MAVLINK_STAMP) | check-tools $(BUILD_ID)
	@mkdir -p $(dir $@)
	$(CXX) $(APP_FLAGS) $(CFLAGS_CXX) -c $< -o $@

$(BUILD)/libarduino.a: $(ARDUINO_OBJ)
	@rm -f $@
	$(AR) rcs $@ $^

$(ELF): $(APP_OBJ) $(BUILD)/libarduino.a
	$(CC) $(LDFLAGS) -o $@ $(APP_OBJ) $(BUILD)/libarduino.a -lm

$(HEX): $(ELF)
	$(OBJCOPY) -O ihex -R .eeprom $< $@

size: $(ELF)
	@$(SIZE) $<

sim: all
	$(MAKE) -C $(TOP)/bench/simavr
	$(TOP)/bench/simavr/build/balancebot-simavr --firmware $(ELF)

host:
	$(MAKE) -C core host

clean:
	rm -rf $(TOP)/build/firmware

-include $(APP_OBJ:.o=.d) $(ARDUINO_OBJ:.o=.d)
