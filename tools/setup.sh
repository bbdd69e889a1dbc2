#!/usr/bin/env bash
# Set up smartbeam on a Debian machine, as root: system packages (only what is missing), the Python build tools,
# then the package itself (its compiled firmware module and the smartbeam-loop executable included).
set -euo pipefail
cd "$(dirname "$0")/.."

need_apt=()
[ -f /usr/include/eigen3/Eigen/Core ] || need_apt+=(libeigen3-dev)
command -v g++ >/dev/null 2>&1 || need_apt+=(g++)
if command -v python3 >/dev/null 2>&1; then
  # The pybind11 module needs the interpreter's headers, which Debian ships apart from python3.
  python3 -c 'import os, sysconfig, sys; sys.exit(0 if os.path.exists(os.path.join(sysconfig.get_paths()["include"], "Python.h")) else 1)' \
    || need_apt+=(python3-dev)
  python3 -m pip --version >/dev/null 2>&1 || need_apt+=(python3-pip)
else
  need_apt+=(python3 python3-dev python3-pip)
fi
# The Cortex-M4F cross toolchain and its emulator (tools/mcu-pil.sh, ctest test_mcu_pil), without QEMU's
# recommended GUI and firmware packages (--no-install-recommends: a third of the install time).
need_mcu=()
for p in gcc-arm-none-eabi libnewlib-arm-none-eabi libstdc++-arm-none-eabi-newlib qemu-system-arm; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || need_mcu+=("$p")
done
if [ ${#need_apt[@]} -gt 0 ] || [ ${#need_mcu[@]} -gt 0 ]; then
  echo "smartbeam setup: apt-get install ${need_apt[*]} ${need_mcu[*]}"
  apt-get update -qq
  if [ ${#need_apt[@]} -gt 0 ]; then DEBIAN_FRONTEND=noninteractive apt-get install -y -qq "${need_apt[@]}"; fi
  if [ ${#need_mcu[@]} -gt 0 ]; then
    DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends "${need_mcu[@]}"
  fi
fi

pip_flags=(--quiet --disable-pip-version-check)
# Debian's own python3 refuses system-wide pip installs (PEP 668); this script is the machine's set-up, as root.
if python3 -c 'import sys, sysconfig, os; sys.exit(0 if os.path.exists(os.path.join(sysconfig.get_path("stdlib"), "EXTERNALLY-MANAGED")) else 1)'; then
  pip_flags+=(--break-system-packages)
fi
echo "smartbeam setup: build tools"
python3 -m pip install "${pip_flags[@]}" "scikit-build-core>=0.10,<2" "pybind11>=2.12,<4" "cmake>=3.18" "ninja>=1.10"
echo "smartbeam setup: pip install .[test] (compiles the firmware module)"
python3 -m pip install "${pip_flags[@]}" --no-build-isolation ".[test]"
command -v pyenv >/dev/null 2>&1 && pyenv rehash || true
echo "smartbeam setup: done ($(command -v smartbeam || echo 'smartbeam not on PATH'))"
