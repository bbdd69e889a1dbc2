#!/usr/bin/env bash
# Set up smartbeam on a Debian machine, as root, without touching the system Python:
#   1. Debian packages, only those missing (the list below);
#   2. a virtual environment, by default <checkout>/.venv (SMARTBEAM_VENV=DIR for another), with the pinned
#      build tools of tools/build-requirements.txt;
#   3. the package built and installed into it (the compiled firmware module and smartbeam-loop included), its
#      CMake build folder inside the environment (<venv>/build), not in the source tree;
#   4. `smartbeam` and `smartbeam-loop` linked into /usr/local/bin (SMARTBEAM_BIN_DIR=DIR for another).
# tools/run-tests.sh uses the same environment. The installed distributions of the system python3 are compared
# before and after: the script fails if it changed them.
set -euo pipefail
cd "$(dirname "$0")/.."
root=$(pwd)
venv=${SMARTBEAM_VENV:-$root/.venv}
bin_dir=${SMARTBEAM_BIN_DIR:-/usr/local/bin}

# Debian packages, one a line: "package|shell test that it is already there".
apt_packages=(
  "libeigen3-dev|test -f /usr/include/eigen3/Eigen/Core"
  "g++|command -v g++"
  "python3|command -v python3"
  # The pybind11 module needs the interpreter's headers, which Debian ships apart from python3.
  "python3-dev|python3 -c 'import os, sysconfig, sys; sys.exit(not os.path.exists(os.path.join(sysconfig.get_paths()[\"include\"], \"Python.h\")))'"
  # Debian's python3 makes virtual environments only with python3-venv (ensurepip).
  "python3-venv|python3 -c 'import ensurepip, venv'"
  # The Cortex-M4F cross toolchain and its emulator (tools/mcu-pil.sh, ctest test_mcu_pil).
  "gcc-arm-none-eabi|command -v arm-none-eabi-g++"
  "libnewlib-arm-none-eabi|test -f /usr/lib/arm-none-eabi/newlib/thumb/v7e-m+fp/hard/libc_nano.a"
  "libstdc++-arm-none-eabi-newlib|test -f /usr/lib/arm-none-eabi/newlib/thumb/v7e-m+fp/hard/libstdc++_nano.a"
  "qemu-system-arm|command -v qemu-system-arm"
)
need_apt=()
for entry in "${apt_packages[@]}"; do
  bash -c "${entry#*|}" >/dev/null 2>&1 || need_apt+=("${entry%%|*}")
done
if [ ${#need_apt[@]} -gt 0 ]; then
  echo "smartbeam setup: apt-get install ${need_apt[*]}"
  apt-get update -qq
  # --no-install-recommends: nothing here needs its recommendations; QEMU's alone are some 150 packages (GUI,
  # GStreamer, Mesa).
  DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends "${need_apt[@]}"
fi

# What the system interpreter has installed (as pip list shows it; importlib works without pip too).
system_dists() {
  python3 -c 'import importlib.metadata as m; print("\n".join(sorted({str(d.metadata["Name"]) + "==" + d.version for d in m.distributions()})))'
}
system_before=$(system_dists)

if ! "$venv/bin/python" -c 'import sys; sys.exit(sys.prefix == sys.base_prefix)' >/dev/null 2>&1; then
  echo "smartbeam setup: virtual environment $venv"
  python3 -m venv "$venv"
fi
py="$venv/bin/python"
pip_flags=(--quiet --disable-pip-version-check)
echo "smartbeam setup: build tools (tools/build-requirements.txt)"
"$py" -m pip install "${pip_flags[@]}" -r tools/build-requirements.txt
echo "smartbeam setup: pip install .[test] into $venv (compiles the firmware module)"
"$py" -m pip install "${pip_flags[@]}" --no-build-isolation -C "build-dir=$venv/build/{wheel_tag}" ".[test]"

mkdir -p "$bin_dir"
for cmd in smartbeam smartbeam-loop; do
  ln -sf "$venv/bin/$cmd" "$bin_dir/$cmd"
done

if [ "$(system_dists)" != "$system_before" ]; then
  echo "smartbeam setup: error: the system python3's installed packages changed:" >&2
  diff <(echo "$system_before") <(system_dists) >&2 || true
  exit 1
fi
found=$(command -v smartbeam || true)
if [ "$found" != "$bin_dir/smartbeam" ]; then
  echo "smartbeam setup: note: 'smartbeam' on PATH is ${found:-missing}, not $bin_dir/smartbeam (put $bin_dir first on PATH, or run $venv/bin/smartbeam)" >&2
fi
echo "smartbeam setup: done ($bin_dir/smartbeam -> $venv/bin/smartbeam; system python3 unchanged)"
