# Build the pegbot firmware for the Arduino Uno (ATmega328P, 16 MHz) with Debian's gcc-avr,
# avr-libc and arduino-core-avr; no Arduino IDE needed.
#   make                 build build/pegbot_fw.elf and .hex (serial at 1,000,000 baud)
#   make BAUD=115200     the same at another rate (the host tries 1,000,000, then 115,200)
#   make PRESCALE=121 COUNT_MIN=103 COUNT_MAX=512 SLEW_COUNTS=17 WATCHDOG_MS=300
#                        the PCA9685's figures; the defaults are the packaged robot.toml's
#                        (`pegbot emulate --make-vars --params ROBOT.toml` prints those of
#                        another robot.toml)
#   make flash PORT=/dev/ttyACM0   upload with avrdude (the Uno's bootloader, 115200 baud)
#   make emulator        build the simavr harness (needs libsimavr-dev, libelf-dev)
ARDUINO ?= /usr/share/arduino/hardware/arduino/avr
CORE := $(ARDUINO)/cores/arduino
VARIANT := $(ARDUINO)/variants/standard
WIRE := $(ARDUINO)/libraries/Wire/src
BUILD ?= build
BAUD ?= 1000000
PRESCALE ?= 121
COUNT_MIN ?= 103
COUNT_MAX ?= 512
SLEW_COUNTS ?= 17
WATCHDOG_MS ?= 300
MCU := atmega328p
FLAGS := -mmcu=$(MCU) -DF_CPU=16000000L -DARDUINO=10819 -DARDUINO_AVR_UNO -DARDUINO_ARCH_AVR \
         -DBAUD=$(BAUD)UL -DPCA_PRESCALE_VALUE=$(PRESCALE) -DCOUNT_MIN=$(COUNT_MIN) \
         -DCOUNT_MAX=$(COUNT_MAX) -DSLEW_COUNTS=$(SLEW_COUNTS) -DWATCHDOG_MS=$(WATCHDOG_MS)UL -Os -flto -ffunction-sections -fdata-sections -I$(CORE) -I$(VARIANT) -I$(WIRE) -I$(WIRE)/utility
CFLAGS := $(FLAGS) -std=gnu11
CXXFLAGS := $(FLAGS) -std=gnu++11 -fno-exceptions -fno-threadsafe-statics -DDECIMAL_DIG=__DECIMAL_DIG__
CC := avr-gcc
CXX := avr-g++

CORE_C := $(wildcard $(CORE)/*.c)
CORE_CPP := $(wildcard $(CORE)/*.cpp)
CORE_S := $(wildcard $(CORE)/*.S)
WIRE_SRC := $(WIRE)/Wire.cpp $(WIRE)/utility/twi.c
CORE_OBJ := $(patsubst $(CORE)/%,$(BUILD)/core/%.o,$(CORE_C) $(CORE_CPP) $(CORE_S))
WIRE_OBJ := $(BUILD)/wire/Wire.cpp.o $(BUILD)/wire/twi.c.o

.PHONY: all flash emulator clean
all: $(BUILD)/pegbot_fw.hex

$(BUILD)/core/%.c.o: $(CORE)/%.c
	@mkdir -p $(dir $@)
	$(CC) $(CFLAGS) -c $< -o $@
$(BUILD)/core/%.cpp.o: $(CORE)/%.cpp
	@mkdir -p $(dir $@)
	$(CXX) $(CXXFLAGS) -c $< -o $@
$(BUILD)/core/%.S.o: $(CORE)/%.S
	@mkdir -p $(dir $@)
	$(CC) $(FLAGS) -x assembler-with-cpp -c $< -o $@
$(BUILD)/wire/Wire.cpp.o: $(WIRE)/Wire.cpp
	@mkdir -p $(dir $@)
	$(CXX) $(CXXFLAGS) -c $< -o $@
$(BUILD)/wire/twi.c.o: $(WIRE)/utility/twi.c
	@mkdir -p $(dir $@)
	$(CC) $(CFLAGS) -c $< -o $@
$(BUILD)/core.a: $(CORE_OBJ)
	avr-gcc-ar rcs $@ $^
$(BUILD)/pegbot_fw.cpp.o: pegbot_fw/pegbot_fw.ino
	@mkdir -p $(BUILD)
	$(CXX) $(CXXFLAGS) -x c++ -include Arduino.h -c $< -o $@
$(BUILD)/pegbot_fw.elf: $(BUILD)/pegbot_fw.cpp.o $(WIRE_OBJ) $(BUILD)/core.a
	$(CC) -mmcu=$(MCU) -Os -flto -Wl,--gc-sections $^ -lm -o $@
	avr-size $@
$(BUILD)/pegbot_fw.hex: $(BUILD)/pegbot_fw.elf
	avr-objcopy -O ihex -R .eeprom $< $@

flash: $(BUILD)/pegbot_fw.hex
	@test -n "$(PORT)" || (echo "usage: make flash PORT=/dev/ttyACM0" >&2; exit 2)
	avrdude -p $(MCU) -c arduino -P $(PORT) -b 115200 -D -U flash:w:$<:i

emulator:
	$(MAKE) -C emulator

clean:
	rm -rf $(BUILD)
	$(MAKE) -C emulator clean
