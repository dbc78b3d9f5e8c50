# firmware/core/Makefile - the pure-logic core: host library, AVR compile check, AVR cycle bench.
#   make -C firmware/core host        -> ../build/host/libbalance_core.so
#   make -C firmware/core avr-check   -> ../build/core-avr/*.o and their avr-size
#   make -C firmware/core avr-bench   -> ../build/core-avr/avrbench.elf (run: make avr-bench-run)
#   make -C firmware/core tables      -> regenerate rng_table.c from gen_tables.py

BUILD    := ../build
HOST_DIR := $(BUILD)/host
AVR_DIR  := $(BUILD)/core-avr

CORE_SRCS := imu.c kalman.c rng.c rng_table.c enkf.c pid.c params.c speed_hold.c calibration.c balance.c clock.c adler32.c
CORE_HDRS := $(wildcard *.h)

HOST_CC   := gcc
HOST_CFLAGS := -std=c11 -O2 -fPIC -Wall -Wextra -Werror -ffp-contract=off

AVR_CC    := avr-gcc
AVR_SIZE  := avr-size
MCU       := atmega328p
F_CPU     := 16000000UL
AVR_CFLAGS := -mmcu=$(MCU) -Os -std=gnu11 -Wall -Wextra -Werror -DF_CPU=$(F_CPU)
SIMAVR    := simavr

AVR_OBJS := $(addprefix $(AVR_DIR)/,$(CORE_SRCS:.c=.o))

.PHONY: host avr-check avr-bench avr-bench-run tables clean

host: $(HOST_DIR)/libbalance_core.so

$(HOST_DIR)/libbalance_core.so: $(CORE_SRCS) core_abi.c $(CORE_HDRS) Makefile
	@mkdir -p $(HOST_DIR)
	$(HOST_CC) $(HOST_CFLAGS) -shared -o $@ $(CORE_SRCS) core_abi.c -lm

avr-check: $(AVR_OBJS)
	$(AVR_SIZE) $(AVR_OBJS)

$(AVR_DIR)/%.o: %.c $(CORE_HDRS) Makefile
	@mkdir -p $(AVR_DIR)
	$(AVR_CC) $(AVR_CFLAGS) -c -o $@ $<

avr-bench: $(AVR_DIR)/avrbench.elf

$(AVR_DIR)/avrbench.elf: avrbench/avrbench.c $(AVR_OBJS)
	$(AVR_CC) $(AVR_CFLAGS) -I. -o $@ avrbench/avrbench.c $(AVR_OBJS) -lm
	$(AVR_SIZE) $@

avr-bench-run: $(AVR_DIR)/avrbench.elf
	$(SIMAVR) -m $(MCU) -f 16000000 $<

tables:
	python3 gen_tables.py > rng_table.c

clean:
	rm -rf $(HOST_DIR) $(AVR_DIR)
