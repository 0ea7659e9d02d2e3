# Entry points for people and CI. Each target installs what is missing
# (tools/install-deps.sh is idempotent), configures, builds, then acts.
BUILD_DIR ?= build
JOBS ?= $(shell nproc)
GENERATOR := $(shell command -v ninja >/dev/null 2>&1 && echo "-G Ninja")
STUDY ?= ../shared/data/sunnybrook_scd_sax/final_data/dicoms/SCD0000101

.PHONY: cli deps configure build run test bench evaluation clean tsan asan fuzz

deps:
	./tools/install-deps.sh

configure: deps
	@if [ ! -f $(BUILD_DIR)/CMakeCache.txt ]; then cmake -S . -B $(BUILD_DIR) $(GENERATOR) -DCMAKE_BUILD_TYPE=RelWithDebInfo; fi

build: configure
	cmake --build $(BUILD_DIR) -j $(JOBS)

# The main job on the built-in default: the window on the built-in distractors
# phantom, 2 x 2 of I, gI, mu, mu*I, playing (without a display, the same
# comparison rendered to build/motiontf-demo.png).
run: build
	$(BUILD_DIR)/gui/motiontf --demo --demo-image $(BUILD_DIR)/motiontf-demo.png

# The command-line pipeline on a study (or the built-in phantom): list, load, motion, two renders, a composed
# cine. Recipes are not echoed: a study folder name can be a patient ID.
cli: build
	@if [ -d "$(STUDY)" ]; then \
	  $(BUILD_DIR)/gui/motiontf info --load $(STUDY); \
	else \
	  rm -rf $(BUILD_DIR)/demo-phantom && $(BUILD_DIR)/gui/motiontf phantom clean --out $(BUILD_DIR)/demo-phantom && \
	  $(BUILD_DIR)/gui/motiontf info --load $(BUILD_DIR)/demo-phantom/dicom; \
	fi
	@rm -rf $(BUILD_DIR)/demo-motion && $(BUILD_DIR)/gui/motiontf flow $(if $(wildcard $(STUDY)),$(STUDY),clean) --out $(BUILD_DIR)/demo-motion
	@$(BUILD_DIR)/gui/motiontf render $(if $(wildcard $(STUDY)),$(STUDY),clean) --phase 4 --design fig3a-intensity --out $(BUILD_DIR)/demo-intensity.png
	@$(BUILD_DIR)/gui/motiontf render $(if $(wildcard $(STUDY)),$(STUDY),clean) --phase 4 --design fig8c-motion-times-intensity --out $(BUILD_DIR)/demo-mu-times-I.png
	@rm -rf $(BUILD_DIR)/demo-cine && $(BUILD_DIR)/gui/motiontf render $(if $(wildcard $(STUDY)),$(STUDY),clean) --design fig8c-motion-times-intensity --size 384 384 --cine $(BUILD_DIR)/demo-cine

test: build
	cd $(BUILD_DIR) && ctest --output-on-failure -j $(JOBS)

bench: build
	./bench/run-benchmarks.sh $(BUILD_DIR)

# docs/EVALUATION.md and docs/evaluation/ regenerated from scratch: the
# paper's figures with numbers, on the phantoms and every series in
# ../shared/data, on this machine (bench/evaluation.sh).
evaluation: build
	./bench/evaluation.sh $(BUILD_DIR)

clean:
	rm -rf $(BUILD_DIR)

# The render, compose and viewer tests under ThreadSanitizer (build-tsan/). The
# libraries we do not build (PoCL, Mesa, Qt, VTK) are not instrumented:
# tools/tsan.supp ignores what happens inside them. Instrumented code runs
# several times slower, so a Qt test function gets 30 minutes, not 5.
tsan: deps
	@if [ ! -f build-tsan/CMakeCache.txt ]; then cmake -S . -B build-tsan $(GENERATOR) -DCMAKE_BUILD_TYPE=RelWithDebInfo -DMOTIONTF_SANITIZE=thread; fi
	cmake --build build-tsan -j $(JOBS) --target motiontf render_tests gui_study_viewer_test gui_playback_test
	cd build-tsan && TSAN_OPTIONS="suppressions=$(CURDIR)/tools/tsan.supp halt_on_error=1 second_deadlock_stack=1" QTEST_FUNCTION_TIMEOUT=1800000 ctest --output-on-failure -R "^(Ray|ReverseBuffer|MotionChain|FramePipeline|Tf|Expression|RenderCli|gui\.StudyViewer|gui\.Playback)"

# The unit tests of import, PACS, anonymiser, the TF language and the command
# line, the bad-input catalogue and the fuzz replays under AddressSanitizer and
# UndefinedBehaviorSanitizer (build-asan/): every undefined behaviour stops the
# test. Leaks are checked over one phantom study's whole path
# (leaks.PhantomPipeline, tools/lsan.supp); elsewhere they are not (PoCL and
# LLVM keep theirs until exit).
ASAN_TARGETS := motiontf dicom_tests pacs_tests render_tests fuzz_dicom_file fuzz_cine_folder fuzz_expression fuzz_design_session fuzz_scene
asan: deps
	@if [ ! -f build-asan/CMakeCache.txt ]; then cmake -S . -B build-asan $(GENERATOR) -DCMAKE_BUILD_TYPE=RelWithDebInfo -DMOTIONTF_SANITIZE=address,undefined; fi
	cmake --build build-asan -j $(JOBS) --target $(ASAN_TARGETS)
	cd build-asan && ASAN_OPTIONS="detect_leaks=0 abort_on_error=1" UBSAN_OPTIONS="print_stacktrace=1 halt_on_error=1" ctest --output-on-failure -j $(JOBS) \
	  -R "^(Scanner|Synthetic|RealSeries|OddFiles|Dcm2niix|Cli|CineLayout|BadInput|pacs|TfDesign|Expression|RenderCli|fuzz\.replay|leaks)"

# Every fuzz target (tests/fuzz) for FUZZ_SECONDS each, FUZZ_JOBS at a time,
# in a clang libFuzzer build with ASan and UBSan (build-fuzz/). Corpora grow in
# build-fuzz/corpus from run to run; a crash fails the target and leaves its
# input in build-fuzz/artifacts. The normal test run does not fuzz: it replays
# tests/fuzz/inputs through each target once.
FUZZ_SECONDS ?= 60
FUZZ_JOBS ?= 1
FUZZ_TARGETS := fuzz_dicom_file fuzz_cine_folder fuzz_expression fuzz_design_session fuzz_scene
fuzz: build
	@if [ ! -f build-fuzz/CMakeCache.txt ]; then CC=clang-14 CXX=clang++-14 cmake -S . -B build-fuzz $(GENERATOR) \
	  -DCMAKE_BUILD_TYPE=RelWithDebInfo -DMOTIONTF_SANITIZE=address,undefined -DMOTIONTF_FUZZ=ON; fi
	cmake --build build-fuzz -j $(JOBS) --target $(FUZZ_TARGETS)
	./tools/fuzz/run.sh build-fuzz $(BUILD_DIR)/gui/motiontf ../shared/data $(FUZZ_SECONDS) $(FUZZ_JOBS)
