# Host build of the ArUcoGlide firmware's portable logic and its unit tests.
#   make test            build and run the tests (non-zero exit on failure)
#   make test BUILD=dir  put the objects elsewhere (the Rust test does this)
CC ?= cc
CFLAGS ?= -std=c99 -O2 -Wall -Wextra -Wpedantic -Wconversion -Wno-sign-conversion
BUILD ?= build

SRC := src/glide_proto.c src/glide_device.c test/test_main.c
HDR := src/glide_proto.h src/glide_device.h

.PHONY: test clean

test: $(BUILD)/test_main
	$(BUILD)/test_main vectors/frames.txt vectors/behaviour.txt

$(BUILD)/test_main: $(SRC) $(HDR)
	@mkdir -p $(BUILD)
	$(CC) $(CFLAGS) -Isrc -o $@ $(SRC)

clean:
	rm -rf $(BUILD)
