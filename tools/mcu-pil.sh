#!/usr/bin/env bash
# Processor-in-the-loop on a Cortex-M4F in QEMU (issue 8): builds the target (firmware/mcu, arm-none-eabi) and
# the host build of the same PIL application, runs it under qemu-system-arm -machine mps2-an386 -icount shift=0,
# compares every recorded sample with the host, measures instructions (trace), estimated cycles, flash, RAM and
# stack per controller, checks nm for allocator symbols and the call graph for soft-double routines reachable
# from a float step, prints the table and, as its LAST line, the one-line JSON. Full figures: build/mcu/pil.json.
#   bash tools/mcu-pil.sh [--check]     --check: exit 1 when a target is missed or the records differ
#   python3 tools/mcu_pil.py table      the table again, from build/mcu/pil.json
# Needs gcc-arm-none-eabi, libnewlib-arm-none-eabi, libstdc++-arm-none-eabi-newlib, qemu-system-arm (tools/setup.sh).
set -euo pipefail
cd "$(dirname "$0")/.."
# --skip-if-no-toolchain (ctest): exit 77 (ctest's SKIP_RETURN_CODE) when the cross toolchain or QEMU is absent.
skip=0
args=()
for a in "$@"; do
  if [ "$a" = "--skip-if-no-toolchain" ]; then skip=1; else args+=("$a"); fi
done
for t in arm-none-eabi-g++ qemu-system-arm cmake python3; do
  if ! command -v "$t" >/dev/null 2>&1; then
    if [ "$skip" = 1 ]; then
      echo "SKIPPED: $t is not installed (Debian: gcc-arm-none-eabi libnewlib-arm-none-eabi libstdc++-arm-none-eabi-newlib qemu-system-arm; bash tools/setup.sh installs them)"
      exit 77
    fi
    echo "mcu-pil.sh: $t not found: run bash tools/setup.sh (README, 'The firmware on a microcontroller')" >&2
    exit 2
  fi
done
# The Python that has the project's dependencies (the force table uses its numpy and smartbeam.control.noise):
# SMARTBEAM_PYTHON, else the set-up's environment (SMARTBEAM_VENV, default .venv), else python3.
py="${SMARTBEAM_PYTHON:-}"
if [ -z "$py" ]; then
  py="${SMARTBEAM_VENV:-$PWD/.venv}/bin/python"
  [ -x "$py" ] || py=$(command -v python3)
fi
gen=(); command -v ninja >/dev/null 2>&1 && gen=(-G Ninja)
jobs="${SMARTBEAM_JOBS:-2}"
mkdir -p build/mcu
log=build/mcu/build.log
: > "$log"
# Build output goes to the log; on failure its end is shown, with the step that failed.
step() {
  if ! "$@" >> "$log" 2>&1; then
    echo "mcu-pil.sh: failed: $*" >&2
    tail -n 40 "$log" >&2
    exit 1
  fi
}
start=$(date +%s)
echo "mcu-pil: building the target (arm-none-eabi, Cortex-M4F) and the host build of the PIL app (log: $log)" >&2
step cmake -S firmware/mcu -B build/mcu/target "${gen[@]}" -DCMAKE_BUILD_TYPE=Release "-DPython3_EXECUTABLE=$py" \
  -DCMAKE_TOOLCHAIN_FILE="$PWD/firmware/mcu/arm-none-eabi-cortex-m4f.cmake"
step cmake --build build/mcu/target -j "$jobs"
step cmake -S firmware/mcu -B build/mcu/host "${gen[@]}" -DCMAKE_BUILD_TYPE=Release "-DPython3_EXECUTABLE=$py"
step cmake --build build/mcu/host -j "$jobs"
echo "mcu-pil: built in $(( $(date +%s) - start )) s" >&2
"$py" tools/mcu_pil.py run --target build/mcu/target --host build/mcu/host --json build/mcu/pil.json ${args[@]+"${args[@]}"}
