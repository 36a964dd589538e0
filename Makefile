# qmcrad - quasi-Monte Carlo radiosity. POSIX make.

CC      ?= cc
CXX     ?= c++
LD      ?= ld
OBJCOPY ?= objcopy
AR      ?= ar
OPT     ?= -O2
WARN     = -std=c11 -Wall -Wextra -Wpedantic -Wshadow -Wstrict-prototypes \
           -Wmissing-prototypes -Wvla
CFLAGS  ?= $(OPT) -g
ALL_CFLAGS = $(WARN) -ffp-contract=off -D_POSIX_C_SOURCE=200809L $(CFLAGS)
LDLIBS   = -lm -lpthread
SAN      = -O1 -g -fsanitize=address,undefined -fno-omit-frame-pointer \
           -fno-sanitize-recover=all

FUZZ_CC      ?= clang
FUZZ_SECONDS ?= 60
FUZZ_FLAGS    = -g -O1 -fsanitize=fuzzer,address,undefined -I.
FUZZERS       = tests/fuzz/fuzz_obj tests/fuzz/fuzz_mtl tests/fuzz/fuzz_image \
                tests/fuzz/fuzz_cli tests/fuzz/fuzz_gzip tests/fuzz/fuzz_png \
                tests/fuzz/fuzz_partial tests/fuzz/fuzz_jpeg
REPLAYS       = tests/fuzz/replay_obj tests/fuzz/replay_mtl tests/fuzz/replay_image \
                tests/fuzz/replay_cli tests/fuzz/replay_gzip tests/fuzz/replay_png \
                tests/fuzz/replay_partial tests/fuzz/replay_jpeg

LIB_SRC  = util.c decimal.c inflate.c png.c jpeg.c halton.c bvh.c elements.c ppm.c texture.c scene.c obj.c raster.c \
           camera.c \
           mesh.c outside.c walk.c qmcrad.c table.c compare.c particles.c partial.c trace.c
LIB_HDR  = qmcrad.h qr_internal.h
TEST_SRC = tests/test.c tests/alloc.c experiments/study.c
TEST_DEF = -DQR_ALLOC_HEADER='"tests/alloc.h"'
EXP_SRC  = experiments/study.c experiments/study.h
LIB_OBJ  = $(LIB_SRC:%.c=build/%.o)
SAN_OBJ  = $(LIB_SRC:%.c=build/san/%.o)

all: qmcrad

# The library for embedding: one relocatable object whose only global
# symbols are the public qr_ ones (everything else compiled with hidden
# visibility, then made local), in libqmcrad.a. Needs GNU binutils' ld -r
# and objcopy; elsewhere, compile the .c files with the program instead.
build/%.o: %.c $(LIB_HDR)
	@mkdir -p build
	$(CC) $(ALL_CFLAGS) -fvisibility=hidden -c -o $@ $<

libqmcrad.a: $(LIB_OBJ)
	$(LD) -r -o build/qmcrad-lib.o $(LIB_OBJ)
	$(OBJCOPY) --localize-hidden build/qmcrad-lib.o
	rm -f $@
	$(AR) rcs $@ build/qmcrad-lib.o

lib: libqmcrad.a

# A German locale for the locale test (decimal commas), if the system has
# none and localedef is here; without one, that test says it did not run.
tests/locale:
	@mkdir -p tests/locale.tmp
	@if localedef -i de_DE -f UTF-8 tests/locale.tmp/de_DE.UTF-8 2>/dev/null || \
	    [ -f tests/locale.tmp/de_DE.UTF-8/LC_NUMERIC ]; then \
	    mv tests/locale.tmp tests/locale; \
	else rm -rf tests/locale.tmp; echo "no localedef: the locale test will not run"; fi

# An embedding of the library (examples/arrays.c) and the ray caster alone
# (bvh.c and util.c): the tests run both.
examples/arrays: examples/arrays.c qmcrad.h libqmcrad.a
	$(CC) $(ALL_CFLAGS) -I. -o $@ examples/arrays.c libqmcrad.a $(LDLIBS)

tests/caster: tests/caster.c bvh.c util.c $(LIB_HDR)
	$(CC) $(ALL_CFLAGS) -I. -o $@ tests/caster.c bvh.c util.c -lm -lpthread

# The reading edition: the paper's method alone, in one file that needs
# only libc and libm (make test checks it against qmcrad).
reading/paper: reading/paper.c
	$(CC) -std=c11 -O2 -Wall -Wextra -Wpedantic -o $@ reading/paper.c -lm

reading: reading/paper

# The program links the library's objects (those of libqmcrad.a).
qmcrad: main.c cli.h $(LIB_OBJ) $(LIB_HDR)
	$(CC) $(ALL_CFLAGS) -o $@ main.c $(LIB_OBJ) $(LDLIBS)

tests/run: $(TEST_SRC) tests/alloc.h experiments/study.h $(LIB_SRC) $(LIB_HDR)
	$(CC) $(ALL_CFLAGS) $(TEST_DEF) -I. -Iexperiments -o $@ $(TEST_SRC) $(LIB_SRC) $(LDLIBS)

tests/run-san: $(TEST_SRC) tests/alloc.h experiments/study.h $(SAN_OBJ) $(LIB_HDR)
	$(CC) $(WARN) -D_POSIX_C_SOURCE=200809L $(SAN) $(TEST_DEF) -DQR_PORTABLE -I. -Iexperiments -o $@ $(TEST_SRC) $(SAN_OBJ) $(LDLIBS)

# The tests drive ./qmcrad too, for exit statuses and the table format.
# First the header as C++ (if there is a C++ compiler), then the suite under
# the sanitizers with smaller loops (and the ray caster's plain C loops
# instead of its SSE2 ones, so both are tested) beside the whole suite, one
# on each core; the sanitizers' output is printed first, so the last line
# is the whole suite's "N passed, N failed".
MPI_BUILD  != if command -v mpicc >/dev/null 2>&1; then echo qmcrad-mpi; fi
TEST_BUILDS = qmcrad tests/run tests/run-san tests/caster examples/arrays reading/paper \
              tests/locale $(REPLAYS) $(MPI_BUILD)

# The builds on both cores (they are half of make test's time), then the
# runs in order.
test:
	$(MAKE) -j2 $(TEST_BUILDS)
	./tests/fuzz/replay_obj tests/corpus/obj
	./tests/fuzz/replay_mtl tests/corpus/mtl
	./tests/fuzz/replay_image tests/corpus/image
	./tests/fuzz/replay_cli tests/corpus/cli
	./tests/fuzz/replay_gzip tests/corpus/gzip
	./tests/fuzz/replay_png tests/corpus/png
	./tests/fuzz/replay_partial tests/corpus/partial
	./tests/fuzz/replay_jpeg tests/corpus/jpeg
	@if command -v npm >/dev/null 2>&1 && [ ! -d build/node_modules/gltf-validator ]; then \
	    timeout 120 $(MAKE) -s validator >/dev/null 2>&1 || \
	    echo "no gltf-validator from npm: the glTF files get structural checks only"; fi
	@if command -v $(MPICC) >/dev/null 2>&1 && command -v mpirun >/dev/null 2>&1; then \
	    sh tests/mpi.sh; \
	else echo "no mpicc and mpirun: qmcrad-mpi not tested"; fi
	sh tests/install.sh
	@if command -v $(CXX) >/dev/null 2>&1; then \
	    $(CXX) -fsyntax-only -Wall -Wextra -Wpedantic -I. tests/cxx.cpp && \
	    echo "qmcrad.h compiles as C++"; fi
	@echo "QR_TEST_QUICK=1 ./tests/run-san & ./tests/run (side by side; their output follows)"
	@QR_TEST_QUICK=1 ./tests/run-san > tests/san.log 2>&1 & san=$$!; \
	    ./tests/run > tests/full.log 2>&1; full=$$?; wait $$san; s=$$?; \
	    cat tests/san.log tests/full.log; rm -f tests/san.log tests/full.log; \
	    [ $$s -eq 0 ] && [ $$full -eq 0 ]

# The same suite under AddressSanitizer and UndefinedBehaviorSanitizer.
check: qmcrad tests/run-san
	QR_TEST_QUICK=1 ./tests/run-san

# The Cornell box from the classic camera: cornell.ppm and cornell.elements.
demo: qmcrad
	./qmcrad -n 4e6 --aa 3 --eye 278,273,-800 --at 278,273,0 --fov 39.3 \
	    -o cornell.ppm --elements cornell.elements scenes/cornell.obj

# One end-to-end run under valgrind's memcheck: no errors, no leaks.
valgrind: qmcrad
	valgrind --error-exitcode=1 --leak-check=full --errors-for-leak-kinds=all \
	    ./qmcrad -q -n 2e4 -j 2 --subdiv 2 --aa 2 --size 64x64 \
	    --preview-every 5000 -o /tmp/qmcrad-valgrind.ppm \
	    --elements /tmp/qmcrad-valgrind.elements scenes/cornell.obj
	rm -f /tmp/qmcrad-valgrind.ppm /tmp/qmcrad-valgrind.elements

# The paper's experiment 2, convergence on the Cornell box, and experiment 3,
# the choice of the default sequence (docs/EXPERIMENTS.md).
experiments/converge: experiments/converge.c $(EXP_SRC) $(LIB_SRC) $(LIB_HDR)
	$(CC) $(ALL_CFLAGS) -I. -o $@ experiments/converge.c experiments/study.c $(LIB_SRC) $(LDLIBS)

experiments/sequences: experiments/sequences.c $(EXP_SRC) $(LIB_SRC) $(LIB_HDR)
	$(CC) $(ALL_CFLAGS) -I. -o $@ experiments/sequences.c experiments/study.c $(LIB_SRC) $(LDLIBS)

experiments/figures: experiments/figures.c $(LIB_SRC) $(LIB_HDR)
	$(CC) $(ALL_CFLAGS) -I. -o $@ experiments/figures.c $(LIB_SRC) $(LDLIBS)

# The pictures of docs/figures (the paper's figures 6 and 5, the lamp's
# edge, the textured box) and their times in docs/figures/figures.md; PNG
# by tools/ppm2png.py (Python 3's zlib).
figures: experiments/figures
	./experiments/figures --out docs/figures --scenes scenes
	for f in docs/figures/*.ppm; do python3 tools/ppm2png.py $$f $${f%.ppm}.png && rm $$f; done

# What a newcomer gets with no flags at all (docs/gallery; about 11 s).
gallery: qmcrad
	sh tools/gallery.sh

experiments: experiments/converge experiments/sequences
	./experiments/converge --out docs/experiments scenes/cornell.obj
	./experiments/sequences --out docs/experiments --scenes scenes

# The golden tables ref/SCENE.elements.gz (tools/refs.sh: 10^8 paths in 16
# replicas a scene; about 5 minutes), which make test checks small runs
# against with qmcrad diff.
refs: qmcrad
	sh tools/refs.sh

# Speed figures (docs/PERFORMANCE.md). With Embree 3 installed (Debian:
# libembree-dev) the bench also times the same rays through rtcIntersect1.
EMBREE  != if [ -f /usr/include/embree3/rtcore.h ]; then echo "-DQR_HAVE_EMBREE -lembree3"; fi
bench/bench: bench/bench.c bench/embree.c bench/bench.h $(LIB_SRC) $(LIB_HDR)
	$(CC) $(ALL_CFLAGS) -I. -Ibench -o $@ bench/bench.c bench/embree.c $(LIB_SRC) $(LDLIBS) $(EMBREE) \
	    -Wl,--wrap=qrB_intersect

# The counting build: nodes, blocks and exact tests per ray (slower, so
# apart from the timings).
bench/counts: bench/bench.c bench/embree.c bench/bench.h $(LIB_SRC) $(LIB_HDR)
	$(CC) $(ALL_CFLAGS) -DQRB_COUNT -I. -Ibench -o $@ bench/bench.c bench/embree.c $(LIB_SRC) \
	    $(LDLIBS) $(EMBREE) -Wl,--wrap=qrB_intersect

# The conference room of figure 6 is read from scenes/ (gzipped, lit by
# scenes/conference-lit.obj's panels). About 3 minutes.
bench: bench/bench bench/counts qmcrad
	./bench/bench scenes/conference-lit.obj
	./bench/counts --rays 200000 scenes/conference-lit.obj
	@echo "== the final pass (--render trace), 16 shadow and 16 gather rays a sample"
	./qmcrad -n 1e6 --render trace --size 512x512 --eye 278,273,-800 --at 278,273,0 \
	    --fov 39.3 -o /tmp/qmcrad-bench-pass.ppm scenes/cornell.obj 2>&1 | grep 'final pass\|the job'
	./qmcrad -n 1e6 --render trace --size 640x480 --eye 1400,400,-200 --at -600,150,-200 \
	    --fov 65 -o /tmp/qmcrad-bench-pass.ppm scenes/conference-lit.obj 2>&1 | grep 'final pass\|the job'
	rm -f /tmp/qmcrad-bench-pass.ppm

# Instructions, cache and branch misses per ray, qmcrad against Embree,
# counted by valgrind's callgrind where perf has no counters (docs/
# PERFORMANCE.md, "Where the caster's time goes"). About 25 minutes.
counters: bench/bench
	sh tools/counters.sh

# The same table bytes from gcc and clang at -O0, -O2, -O3 -march=native,
# and from aarch64 under qemu where its tools are installed.
crosscheck:
	sh tests/crosscheck.sh

# Fuzzing with libFuzzer (clang). `make fuzz` builds the three harnesses and
# runs each for FUZZ_SECONDS over a scratch corpus seeded from tests/corpus;
# findings go to tests/fuzz/work/. The replay binaries (gcc, sanitizers)
# run tests/corpus through the same harnesses in `make test`.

tests/fuzz/fuzz_%: tests/fuzz/fuzz_%.c tests/fuzz/solve.h main.c cli.h $(LIB_SRC) $(LIB_HDR)
	$(FUZZ_CC) $(FUZZ_FLAGS) -o $@ $< $(LIB_SRC) -lm -lpthread

# The replays and tests/run-san share one sanitized build of the library,
# with the tests' allocator (which fails only when a test asks) and the ray
# caster's plain C loops (SAN_OBJ, at the top).
build/san/%.o: %.c $(LIB_HDR) tests/alloc.h
	@mkdir -p build/san
	$(CC) $(WARN) -D_POSIX_C_SOURCE=200809L $(SAN) $(TEST_DEF) -DQR_PORTABLE -c -o $@ $<

tests/fuzz/replay_%: tests/fuzz/fuzz_%.c tests/fuzz/replay.c tests/fuzz/solve.h main.c cli.h $(SAN_OBJ) $(LIB_HDR)
	$(CC) $(WARN) -D_POSIX_C_SOURCE=200809L $(SAN) $(TEST_DEF) -DQR_PORTABLE -I. -o $@ $< tests/fuzz/replay.c tests/alloc.c $(SAN_OBJ) $(LDLIBS)

fuzz: $(FUZZERS)
	@mkdir -p tests/fuzz/work
	for f in obj mtl image cli gzip png partial jpeg; do \
	    mkdir -p tests/fuzz/work/$$f && \
	    ./tests/fuzz/fuzz_$$f -max_total_time=$(FUZZ_SECONDS) -timeout=10 \
	        -rss_limit_mb=2048 -artifact_prefix=tests/fuzz/work/$$f- \
	        tests/fuzz/work/$$f tests/corpus/$$f || exit 1; done

# The walk on several processes (Open MPI's mpicc; Debian: libopenmpi-dev,
# openmpi-bin). Optional: nothing else needs it.
MPICC ?= mpicc
qmcrad-mpi: mpi/qmcrad-mpi.c main.c cli.h $(LIB_OBJ) $(LIB_HDR)
	$(MPICC) $(ALL_CFLAGS) -I. -DQRC_NO_MAIN -o $@ mpi/qmcrad-mpi.c main.c $(LIB_OBJ) $(LDLIBS)

mpi: qmcrad-mpi

# The Khronos glTF validator from the npm registry, for the tests' glTF
# check (without it they check the files' structure themselves).
validator:
	@mkdir -p build
	cd build && npm install --no-save --silent gltf-validator@2.0.0-dev.3.10

# Installed as a C tool is: the program, the header, the library, its
# pkg-config file and the man page, under $(DESTDIR)$(PREFIX).
PREFIX  ?= /usr/local
DESTDIR ?=
INSTALL_FILES = bin/qmcrad include/qmcrad.h lib/libqmcrad.a lib/pkgconfig/qmcrad.pc \
                share/man/man1/qmcrad.1

install: qmcrad libqmcrad.a
	mkdir -p $(DESTDIR)$(PREFIX)/bin $(DESTDIR)$(PREFIX)/include \
	    $(DESTDIR)$(PREFIX)/lib/pkgconfig $(DESTDIR)$(PREFIX)/share/man/man1
	cp qmcrad $(DESTDIR)$(PREFIX)/bin/qmcrad
	cp qmcrad.h $(DESTDIR)$(PREFIX)/include/qmcrad.h
	cp libqmcrad.a $(DESTDIR)$(PREFIX)/lib/libqmcrad.a
	cp qmcrad.1 $(DESTDIR)$(PREFIX)/share/man/man1/qmcrad.1
	printf 'prefix=%s\nincludedir=$${prefix}/include\nlibdir=$${prefix}/lib\n\nName: qmcrad\nDescription: %s\nVersion: %s\nCflags: -I$${includedir}\nLibs: -L$${libdir} -lqmcrad\nLibs.private: -lm -lpthread\n' \
	    '$(PREFIX)' "quasi-Monte Carlo radiosity (Keller's quasi-random walk)" \
	    "$$(sed -n 's/^#define QR_VERSION "\(.*\)"/\1/p' qmcrad.h)" \
	    > $(DESTDIR)$(PREFIX)/lib/pkgconfig/qmcrad.pc

uninstall:
	for f in $(INSTALL_FILES); do rm -f $(DESTDIR)$(PREFIX)/$$f; done

clean:
	rm -f qmcrad qmcrad-mpi tests/run tests/run-san tests/caster examples/arrays libqmcrad.a \
	    reading/paper
	rm -f experiments/converge experiments/sequences experiments/figures bench/bench bench/counts cornell.elements cornell.ppm
	rm -rf build tests/fuzz/work tests/locale $(FUZZERS) $(REPLAYS)

.PHONY: all lib test check crosscheck demo refs install uninstall reading experiments figures gallery validator mpi bench counters fuzz valgrind clean
