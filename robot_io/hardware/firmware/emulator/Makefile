# The simavr harness that runs the firmware and exposes its UART as a pty.
CFLAGS ?= -O2 -Wall -Wextra
BUILD ?= build
SIMAVR_CFLAGS := $(shell pkg-config --cflags simavr 2>/dev/null || echo -I/usr/include/simavr)
SIMAVR_LIBS := $(shell pkg-config --libs simavr 2>/dev/null || echo -lsimavr)

.PHONY: all clean
all: $(BUILD)/harness
$(BUILD)/harness: harness.c
	@mkdir -p $(BUILD)
	$(CC) $(CFLAGS) $(SIMAVR_CFLAGS) $< -o $@ $(SIMAVR_LIBS) -lelf -lutil
clean:
	rm -rf $(BUILD)
