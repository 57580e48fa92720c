# firmware/Makefile -- arclight luminaire firmware, its native tests and the simavr harness.
#
#   make -C firmware            both boards (uno, nano) + size report + build/size.json
#   make -C firmware uno|nano   one board: build/<board>/arclight_luminaire.{elf,hex}
#   make -C firmware native     every portable src/**/*.cpp + each tests/*.cpp -> build/native/<test>,
#                               and each tools/*.cpp -> build/native/tools/<tool>
#   make -C firmware native-check   build and run every native test program
#   make -C firmware sim        the simavr harness -> build/sim/arclight-simboard
#   make -C firmware pins       regenerate src/board/pins.h from hardware/pins.json
#   make -C firmware clean
#
# Uses Debian's Arduino AVR core (arduino-core-avr) and gcc-avr 5.4; see firmware/README.md.

FW_DIR   := $(patsubst %/,%,$(dir $(abspath $(lastword $(MAKEFILE_LIST)))))
ROOT     := $(abspath $(FW_DIR)/..)
SKETCH   := arclight_luminaire
SKETCH_DIR := $(FW_DIR)/$(SKETCH)
SRC_DIR  := $(SKETCH_DIR)/src
BUILD    := $(FW_DIR)/build
ARDUINO_DIR ?= /usr/share/arduino/hardware/arduino/avr
CORE_DIR := $(ARDUINO_DIR)/cores/arduino
PYTHON   ?= python3

AVR_CC      := avr-gcc
AVR_CXX     := avr-g++
AVR_AR      := avr-gcc-ar
AVR_OBJCOPY := avr-objcopy
AVR_SIZE    := avr-size
HOST_CC     ?= gcc
HOST_CXX    ?= g++

MCU      := atmega328p
# The one definition of the clock (SPEC §1.2): the AVR, native, self-test and simboard builds all take it.
F_CPU    := 16000000L
FLASH_LIMIT := 16384
RAM_LIMIT   := 1024
BOARDS   := uno nano
VARIANT_uno  := standard
VARIANT_nano := eightanaloginputs
DEFINE_uno   := -DARDUINO_AVR_UNO
DEFINE_nano  := -DARDUINO_AVR_NANO

# ---- Sources ----------------------------------------------------------------------------------------
# Every .cpp/.c under the sketch's src/ (recursive): files others add are picked up automatically.
SRC_CPP  := $(sort $(shell find $(SRC_DIR) -name '*.cpp'))
SRC_C    := $(sort $(shell find $(SRC_DIR) -name '*.c'))
SRC_HDRS := $(sort $(shell find $(SRC_DIR) -name '*.h'))
INO      := $(SKETCH_DIR)/$(SKETCH).ino
CORE_C   := $(wildcard $(CORE_DIR)/*.c)
CORE_CPP := $(wildcard $(CORE_DIR)/*.cpp)
CORE_S   := $(wildcard $(CORE_DIR)/*.S)
# Portable sources: those that include neither Arduino.h nor an <avr/...> header.
NATIVE_SRC := $(sort $(shell grep -L -E '^[[:space:]]*\#[[:space:]]*include[[:space:]]*[<"](avr/|util/|Arduino\.h)' $(SRC_CPP) /dev/null 2>/dev/null | grep -v '^/dev/null$$'))
TEST_SRC   := $(sort $(wildcard $(FW_DIR)/tests/*.cpp))
TESTS      := $(patsubst $(FW_DIR)/tests/%.cpp,$(BUILD)/native/%,$(TEST_SRC))
# Host tools built from the portable code (not tests): tools/NAME.cpp -> build/native/tools/NAME.
TOOL_SRC   := $(sort $(wildcard $(FW_DIR)/tools/*.cpp))
TOOLS      := $(patsubst $(FW_DIR)/tools/%.cpp,$(BUILD)/native/tools/%,$(TOOL_SRC))

# Link order of the sketch's objects: LTO lays the functions out in it, and this one (found by trying orders)
# puts more calls within rcall's reach than the sorted order (-80 B of flash). Sources not named follow, sorted.
LINK_ORDER := src/protocol/console.cpp src/protocol/record.cpp src/app/ws2812_avr.cpp src/protocol/frames.cpp \
              src/app/ws2812.cpp src/board/board_native.cpp src/protocol/schedule.cpp src/protocol/crc.cpp \
              src/board/board_avr.cpp src/protocol/al_io.cpp src/protocol/decoder.cpp src/app/feeder.cpp \
              $(SKETCH).ino src/protocol/gopa.cpp src/protocol/settings.cpp src/board/board_common.cpp
SK_LINK_SRC := $(LINK_ORDER) $(filter-out $(LINK_ORDER),$(patsubst $(SKETCH_DIR)/%,%,$(SRC_CPP) $(SRC_C)))

# ---- Flags -----------------------------------------------------------------------------------------
# Size flags (each measured on the uno build, firmware/README.md "Size"): -mcall-prologues, -mrelax,
# -fno-move-loop-invariants, the two inline limits, -mstrict-X (-86 B), -fno-expensive-optimizations (-16 B),
# -fno-tree-scev-cprop (-10 B), -fno-if-conversion (-12 B), -fno-tree-loop-ivcanon (-42 B), -fno-tree-ter (-20 B),
# -fno-reorder-functions (-52 B: more calls within rcall reach).
AVR_SIZE_FLAGS := -mcall-prologues -mrelax -fno-move-loop-invariants --param=max-inline-insns-auto=4 \
              --param=max-inline-insns-single=10 -mstrict-X -fno-expensive-optimizations -fno-tree-scev-cprop \
              -fno-if-conversion -fno-tree-loop-ivcanon -fno-tree-ter -fno-reorder-functions
AVR_COMMON := -mmcu=$(MCU) -DF_CPU=$(F_CPU) -DARDUINO=10819 -DARDUINO_ARCH_AVR $(AVR_SIZE_FLAGS) \
              -DDECIMAL_DIG=__DECIMAL_DIG__ -Os -g -ffunction-sections -fdata-sections -flto -MMD -MP
AVR_CFLAGS   := -std=gnu11
AVR_CXXFLAGS := -std=gnu++11 -fno-exceptions -fno-threadsafe-statics
# The Arduino core is third-party code: quiet, and -fpermissive as the Arduino IDE builds it.
CORE_WARN    := -w
CORE_CXXX    := -fpermissive
# Our code: warnings on (no -Werror on the AVR side; the native build is -Werror).
SKETCH_WARN  := -Wall -Wextra
AVR_LDFLAGS  := -mmcu=$(MCU) -Os -flto -fuse-linker-plugin -Wl,--gc-sections $(AVR_SIZE_FLAGS)

NATIVE_CXXFLAGS := -std=c++17 -O1 -g -Wall -Wextra -Werror -DF_CPU=$(F_CPU) -I$(SRC_DIR) -MMD -MP

SIM_CFLAGS  := -std=gnu11 -O2 -g -Wall -Wextra -Werror -DF_CPU_HZ=$(F_CPU) -I/usr/include/simavr
SIM_LDLIBS  := -lsimavr -lutil

Q ?= @

.PHONY: all uno nano size native native-check sim pins pins-check clean help FORCE
FORCE:
.DEFAULT_GOAL := all
# Keep objects built through pattern chains (no rebuild when up to date).
.SECONDARY:

all: $(foreach b,$(BOARDS),$(BUILD)/$(b)/$(SKETCH).hex)
	$(Q)$(MAKE) --no-print-directory -f $(firstword $(MAKEFILE_LIST)) size

help:
	@sed -n '3,11p' $(firstword $(MAKEFILE_LIST))

# ---- Pin map check ---------------------------------------------------------------------------------
PINS_JSON := $(ROOT)/hardware/pins.json
PINS_H    := $(SRC_DIR)/board/pins.h
PINS_PY   := $(ROOT)/host/arclight/board/pins.py
PINS_OK   := $(BUILD)/pins.ok

$(PINS_OK): $(PINS_JSON) $(PINS_H) $(PINS_PY)
	$(Q)mkdir -p $(@D)
	$(Q)$(PYTHON) $(PINS_PY) --json $(PINS_JSON) --check $(PINS_H)
	$(Q)touch $@

pins-check: $(PINS_OK)

pins:
	$(PYTHON) $(PINS_PY) --json $(PINS_JSON) --write $(PINS_H)

# ---- Per-board AVR build ----------------------------------------------------------------------------
# $(1) = board name
define BOARD_RULES
B_$(1)      := $(BUILD)/$(1)
INC_$(1)    := -I$(CORE_DIR) -I$(ARDUINO_DIR)/variants/$(VARIANT_$(1))
FLAGS_$(1)  := $(AVR_COMMON) $(DEFINE_$(1)) $$(INC_$(1))
CORE_OBJ_$(1) := $$(patsubst $(CORE_DIR)/%,$(BUILD)/$(1)/core/%.o,$(CORE_C) $(CORE_CPP) $(CORE_S))
SK_OBJ_$(1)   := $$(patsubst %,$(BUILD)/$(1)/sketch/%.o,$(SK_LINK_SRC))

$(1): $(BUILD)/$(1)/$(SKETCH).hex
	$(Q)$(MAKE) --no-print-directory -f $(firstword $(MAKEFILE_LIST)) size SIZE_BOARDS=$(1)

# The flags every object and the link of this board take, rewritten only when they change: a changed flag
# (a size flag tried, an -O level) rebuilds the board, as a changed source does.
ALL_FLAGS_$(1) := $$(FLAGS_$(1)) $(AVR_CFLAGS) $(AVR_CXXFLAGS) $(CORE_CXXX) $(CORE_WARN) $(SKETCH_WARN) $(AVR_LDFLAGS)
$(BUILD)/$(1)/flags.txt: FORCE
	$(Q)mkdir -p $$(@D)
	$(Q)echo '$$(ALL_FLAGS_$(1))' | cmp -s - $$@ || echo '$$(ALL_FLAGS_$(1))' > $$@

$(BUILD)/$(1)/core/%.c.o: $(CORE_DIR)/%.c $(BUILD)/$(1)/flags.txt
	$(Q)mkdir -p $$(@D)
	$(Q)$(AVR_CC) $$(FLAGS_$(1)) $(AVR_CFLAGS) $(CORE_WARN) -c $$< -o $$@
$(BUILD)/$(1)/core/%.cpp.o: $(CORE_DIR)/%.cpp $(BUILD)/$(1)/flags.txt
	$(Q)mkdir -p $$(@D)
	$(Q)$(AVR_CXX) $$(FLAGS_$(1)) $(AVR_CXXFLAGS) $(CORE_CXXX) $(CORE_WARN) -c $$< -o $$@
$(BUILD)/$(1)/core/%.S.o: $(CORE_DIR)/%.S $(BUILD)/$(1)/flags.txt
	$(Q)mkdir -p $$(@D)
	$(Q)$(AVR_CC) $$(FLAGS_$(1)) -x assembler-with-cpp -c $$< -o $$@
$(BUILD)/$(1)/core.a: $$(CORE_OBJ_$(1))
	$(Q)rm -f $$@
	$(Q)$(AVR_AR) rcs $$@ $$^

$(BUILD)/$(1)/sketch/%.cpp.o: $(SKETCH_DIR)/%.cpp $(BUILD)/$(1)/flags.txt | $(PINS_OK)
	$(Q)mkdir -p $$(@D)
	$(Q)echo "  CXX [$(1)] $$*.cpp"
	$(Q)$(AVR_CXX) $$(FLAGS_$(1)) $(AVR_CXXFLAGS) $(SKETCH_WARN) -I$(SRC_DIR) -c $$< -o $$@
$(BUILD)/$(1)/sketch/%.c.o: $(SKETCH_DIR)/%.c $(BUILD)/$(1)/flags.txt | $(PINS_OK)
	$(Q)mkdir -p $$(@D)
	$(Q)echo "  CC  [$(1)] $$*.c"
	$(Q)$(AVR_CC) $$(FLAGS_$(1)) $(AVR_CFLAGS) $(SKETCH_WARN) -I$(SRC_DIR) -c $$< -o $$@
# The .ino is C++ with Arduino.h included first (the IDE does the same; we add no prototypes, so the
# sketch declares functions before use).
$(BUILD)/$(1)/sketch/$(SKETCH).ino.o: $(INO) $(BUILD)/$(1)/flags.txt | $(PINS_OK)
	$(Q)mkdir -p $$(@D)
	$(Q)echo "  CXX [$(1)] $(SKETCH).ino"
	$(Q)$(AVR_CXX) $$(FLAGS_$(1)) $(AVR_CXXFLAGS) $(SKETCH_WARN) -I$(SKETCH_DIR) -include Arduino.h \
	    -x c++ -c $$< -o $$@

$(BUILD)/$(1)/$(SKETCH).elf: $$(SK_OBJ_$(1)) $(BUILD)/$(1)/core.a $(BUILD)/$(1)/flags.txt
	$(Q)echo "  LD  [$(1)] $$(@F)"
	$(Q)$(AVR_CC) $(AVR_LDFLAGS) -o $$@ $$(SK_OBJ_$(1)) $(BUILD)/$(1)/core.a -lm
$(BUILD)/$(1)/$(SKETCH).hex: $(BUILD)/$(1)/$(SKETCH).elf
	$(Q)$(AVR_OBJCOPY) -O ihex -R .eeprom -R .mmcu $$< $$@

-include $$(CORE_OBJ_$(1):.o=.d) $$(SK_OBJ_$(1):.o=.d)
endef
$(foreach b,$(BOARDS),$(eval $(call BOARD_RULES,$(b))))

# ---- Size report -----------------------------------------------------------------------------------
# flash = .text + .data (initialisers live in flash), RAM = .data + .bss + .noinit (static RAM), stack = the
# peak measured on the simulated board by painting (sim/stack_workload.txt: boot, GOPA mode, SAVE, a live
# change, TEST, a compact record's AZ, LOAD, GET, STATUS, a reset into the saved settings; simboard --stack-paint). The RAM budget
# holds static + stack. size.txt and size.json are written under a per-process name and renamed: builds that
# run at once (parallel test workers) never read a half-written report.
SIZE_BOARDS ?= $(BOARDS)
size: $(foreach b,$(BOARDS),$(BUILD)/$(b)/stack.txt)
	$(Q)tmp=$(BUILD)/size.$$$$; \
	for b in $(BOARDS); do \
	  elf=$(BUILD)/$$b/$(SKETCH).elf; [ -f $$elf ] || continue; \
	  $(AVR_SIZE) -A $$elf | awk -v b=$$b -v st=$$(cat $(BUILD)/$$b/stack.txt) \
	    '$$1==".text"||$$1==".data"{f+=$$2} \
	    $$1==".data"||$$1==".bss"||$$1==".noinit"{r+=$$2} END{print b, f+0, r+0, st+0}'; \
	done > $$tmp.txt; \
	awk -v fl=$(FLASH_LIMIT) -v rl=$(RAM_LIMIT) -v show="$(SIZE_BOARDS)" -v out=$$tmp.json ' \
	  BEGIN{n=split(show,s," "); for(i=1;i<=n;i++) want[s[i]]=1} \
	  {if($$1 in want) printf "  SIZE [%s] flash %5d / %d B (%4.1f%%)   RAM %4d static + %3d stack = %4d / %d B (%4.1f%%)\n", \
	     $$1,$$2,fl,100*$$2/fl,$$3,$$4,$$3+$$4,rl,100*($$3+$$4)/rl; \
	   j=j sep sprintf("\"%s\": {\"flash_bytes\": %d, \"ram_bytes\": %d, \"stack_peak_bytes\": %d, \"ram_with_stack_bytes\": %d}",$$1,$$2,$$3,$$4,$$3+$$4); sep=", "; \
	   if($$2>fl||$$3+$$4>rl) over=over " " $$1} \
	  END{printf "{\"flash_limit_bytes\": %d, \"ram_limit_bytes\": %d, \"boards\": {%s}}\n",fl,rl,j > out; \
	      if(over!=""){print "  SIZE error: over the flash or RAM (static + stack) limit:" over > "/dev/stderr"; exit 1}}' \
	  $$tmp.txt; rc=$$?; \
	mv -f $$tmp.txt $(BUILD)/size.txt && mv -f $$tmp.json $(BUILD)/size.json; exit $$rc

# ---- Native build ----------------------------------------------------------------------------------
NATIVE_OBJ := $(patsubst $(SRC_DIR)/%.cpp,$(BUILD)/native/obj/src/%.o,$(NATIVE_SRC))

native: $(TESTS) $(TOOLS)

native-check: native
	$(Q)set -e; for t in $(TESTS); do echo "  RUN $$(basename $$t)"; $$t; done

$(BUILD)/native/obj/src/%.o: $(SRC_DIR)/%.cpp | $(PINS_OK)
	$(Q)mkdir -p $(@D)
	$(Q)echo "  CXX [native] src/$*.cpp"
	$(Q)$(HOST_CXX) $(NATIVE_CXXFLAGS) -c $< -o $@
$(BUILD)/native/obj/tests/%.o: $(FW_DIR)/tests/%.cpp | $(PINS_OK)
	$(Q)mkdir -p $(@D)
	$(Q)echo "  CXX [native] tests/$*.cpp"
	$(Q)$(HOST_CXX) $(NATIVE_CXXFLAGS) -c $< -o $@
$(BUILD)/native/%: $(BUILD)/native/obj/tests/%.o $(NATIVE_OBJ)
	$(Q)echo "  LD  [native] $*"
	$(Q)$(HOST_CXX) -o $@ $^

$(BUILD)/native/obj/tools/%.o: $(FW_DIR)/tools/%.cpp | $(PINS_OK)
	$(Q)mkdir -p $(@D)
	$(Q)echo "  CXX [native] tools/$*.cpp"
	$(Q)$(HOST_CXX) $(NATIVE_CXXFLAGS) -c $< -o $@
$(BUILD)/native/tools/%: $(BUILD)/native/obj/tools/%.o $(NATIVE_OBJ)
	$(Q)mkdir -p $(@D)
	$(Q)echo "  LD  [native] tools/$*"
	$(Q)$(HOST_CXX) -o $@ $^

-include $(patsubst $(FW_DIR)/tools/%.cpp,$(BUILD)/native/obj/tools/%.d,$(TOOL_SRC))
-include $(NATIVE_OBJ:.o=.d) $(patsubst $(FW_DIR)/tests/%.cpp,$(BUILD)/native/obj/tests/%.d,$(TEST_SRC))

# ---- Simulation harness ----------------------------------------------------------------------------
SIM_SRC := $(sort $(wildcard $(FW_DIR)/sim/*.c))
SIM_BIN := $(BUILD)/sim/arclight-simboard

SELFTEST_SRC := $(sort $(wildcard $(FW_DIR)/sim/selftest/*.c))
SELFTEST_CPP := $(sort $(wildcard $(FW_DIR)/sim/selftest/*.cpp))
SELFTEST_ELF := $(patsubst $(FW_DIR)/sim/selftest/%.c,$(BUILD)/sim/selftest_%.elf,$(SELFTEST_SRC)) \
                $(patsubst $(FW_DIR)/sim/selftest/%.cpp,$(BUILD)/sim/selftest_%.elf,$(SELFTEST_CPP))
BOARD_AVR_SRC := $(SRC_DIR)/board/board_avr.cpp $(SRC_DIR)/board/board_common.cpp

sim: $(SIM_BIN) $(SELFTEST_ELF)

# Harness self-test firmware (plain avr-libc, no Arduino core): exercises resets and EEPROM.
$(BUILD)/sim/selftest_%.elf: $(FW_DIR)/sim/selftest/%.c
	$(Q)mkdir -p $(@D)
	$(Q)echo "  CC  [sim] $(@F)"
	$(Q)$(AVR_CC) -mmcu=$(MCU) -DF_CPU=$(F_CPU) -Os -std=gnu11 -Wall -Wextra -Werror -o $@ $<
# ... and on the real board layer, without the Arduino core.
$(BUILD)/sim/selftest_%.elf: $(FW_DIR)/sim/selftest/%.cpp $(BOARD_AVR_SRC) $(wildcard $(SRC_DIR)/board/*.h) | $(PINS_OK)
	$(Q)mkdir -p $(@D)
	$(Q)echo "  CXX [sim] $(@F)"
	$(Q)$(AVR_CXX) -mmcu=$(MCU) -DF_CPU=$(F_CPU) -Os -flto $(AVR_CXXFLAGS) -Wall -Wextra -Werror -I$(SRC_DIR) \
	    -o $@ $(filter %.cpp,$^)
# Self-tests of portable protocol code name its sources here (linked as the sketch has them).
$(BUILD)/sim/selftest_azimuth_cycles.elf: $(SRC_DIR)/protocol/record.cpp $(SRC_DIR)/protocol/crc.cpp \
    $(wildcard $(SRC_DIR)/protocol/*.h)

$(SIM_BIN): $(SIM_SRC) $(wildcard $(FW_DIR)/sim/*.h)
	$(Q)mkdir -p $(@D)
	$(Q)echo "  CC  [sim] $(@F)"
	$(Q)$(HOST_CC) $(SIM_CFLAGS) -o $@ $(SIM_SRC) $(SIM_LDLIBS)

# The stack peak for the size report (after SIM_BIN: prerequisites are expanded when read).
STACK_INPUT := $(FW_DIR)/sim/stack_workload.txt
$(BUILD)/%/stack.txt: $(BUILD)/%/$(SKETCH).elf $(SIM_BIN) $(STACK_INPUT)
	$(Q)rm -f $(@D)/stack-eeprom.bin
	$(Q)end=$$(avr-nm $< | awk '$$3=="_end"{print "0x" substr($$1, length($$1) - 3)}'); \
	  $(SIM_BIN) --fast --eeprom $(@D)/stack-eeprom.bin --uart-input $(STACK_INPUT) --duration-ms 1500 \
	    --reset-at 16000000 --stack-paint $$end $< 2>&1 >/dev/null \
	  | sed -n 's/.*STACK peak \([0-9]*\) B.*/\1/p' > $@.tmp
	$(Q)test -s $@.tmp || { echo "  SIZE error: no stack measurement for $<" >&2; exit 1; }
	$(Q)mv $@.tmp $@

clean:
	rm -rf $(BUILD)
