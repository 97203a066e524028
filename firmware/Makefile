# One-command build of the acquisition-board firmware (Debian toolchain:
# gcc-avr, avr-libc, binutils-avr; simulator harness: libsimavr-dev).
#
#   make -C firmware          image (build/deap_board.elf/.hex), size report,
#                             host test shell, simavr harness
#   make -C firmware flash PORT=/dev/ttyACM0
#
# Flash and RAM are checked against the ATmega2560 (256 KiB flash minus the
# 8 KiB bootloader, 8 KiB SRAM minus a stack reserve): the build fails if the
# image does not fit.

MCU := atmega2560
F_CPU := 16000000UL
BUILD := build
CORE := core/proto.c core/safety.c core/sampler.c core/board.c
AVR_SRC := avr/main.c avr/uart.c avr/spi.c

AVR_CC := avr-gcc
AVR_OBJCOPY := avr-objcopy
AVR_SIZE := avr-size
AVR_CFLAGS := -mmcu=$(MCU) -DF_CPU=$(F_CPU) -Os -std=gnu11 -Wall -Wextra -Werror \
	-ffunction-sections -fdata-sections -Icore -Iavr
AVR_LDFLAGS := -mmcu=$(MCU) -Wl,--gc-sections

HOST_CC ?= cc
HOST_CFLAGS := -O2 -std=c11 -Wall -Wextra -Werror -Icore

FLASH_LIMIT := 253952   # 262144 - 8192 (stk500v2 bootloader)
RAM_LIMIT := 7168       # 8192 - 1024 reserved for the stack

PORT ?= /dev/ttyACM0

.PHONY: all image shell sim size flash clean

all: image shell sim size

image: $(BUILD)/deap_board.hex
shell: $(BUILD)/core_shell
sim: $(BUILD)/deap_sim

$(BUILD):
	mkdir -p $@

$(BUILD)/deap_board.elf: $(CORE) $(AVR_SRC) $(wildcard core/*.h avr/*.h) | $(BUILD)
	$(AVR_CC) $(AVR_CFLAGS) $(AVR_LDFLAGS) $(CORE) $(AVR_SRC) -o $@

$(BUILD)/deap_board.hex: $(BUILD)/deap_board.elf
	$(AVR_OBJCOPY) -O ihex -R .eeprom $< $@

$(BUILD)/core_shell: $(CORE) tests/core_shell.c $(wildcard core/*.h) | $(BUILD)
	$(HOST_CC) $(HOST_CFLAGS) $(CORE) tests/core_shell.c -o $@

$(BUILD)/deap_sim: sim/deap_sim.c $(wildcard sim/*.h) avr/spi.h | $(BUILD)
	$(HOST_CC) -O2 -std=gnu11 -Wall -Wextra -Iavr -I/usr/include/simavr sim/deap_sim.c \
		-o $@ -lsimavr -lpthread -lutil

# flash = .text + .data, RAM = .data + .bss; both must fit
size: $(BUILD)/deap_board.elf
	@$(AVR_SIZE) -A $< | awk -v fl=$(FLASH_LIMIT) -v rl=$(RAM_LIMIT) ' \
		$$1==".text"{t=$$2} $$1==".data"{d=$$2} $$1==".bss"{b=$$2} \
		END{printf "flash: %d bytes (%.1f%% of %d)\nram: %d bytes (%.1f%% of %d)\n", \
		t+d, 100*(t+d)/fl, fl, d+b, 100*(d+b)/rl, rl; \
		if (t+d>fl || d+b>rl) {print "error: the image does not fit the ATmega2560"; exit 1}}'

flash: $(BUILD)/deap_board.hex
	avrdude -p m2560 -c wiring -P $(PORT) -b 115200 -D -U flash:w:$<:i

clean:
	rm -rf $(BUILD)
