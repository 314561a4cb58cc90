#!/usr/bin/env bash
# Install what is missing into the project's virtual environment (or the active one).
#   scripts/install.sh [test]      TORCH_SPEC=torch==2.13.0 by default; TORCH_SPEC=skip keeps any torch
#   (test: also a LaTeX engine, pdflatex, where apt-get can install it; elsewhere it says how)
set -euo pipefail
cd "$(dirname "$0")/.."
extra="${1:-}"
PYTHON="${PYTHON:-python3}"
VENV="${VIRTUAL_ENV:-$PWD/.venv}"
TORCH_SPEC="${TORCH_SPEC:-torch==2.13.0}"

say() { printf 'bench install: %s\n' "$*" >&2; }

# 1. Open3D's wheel needs the system library libusb-1.0.
if ! { ldconfig -p 2>/dev/null | grep -q 'libusb-1\.0\.so\.0'; } && [ ! -e /usr/lib/x86_64-linux-gnu/libusb-1.0.so.0 ] && [ ! -e /usr/lib/aarch64-linux-gnu/libusb-1.0.so.0 ]; then
  if [ "$(id -u)" = 0 ] && command -v apt-get >/dev/null; then
    say "installing libusb-1.0-0 (needed by open3d) with apt-get"
    (apt-get install -y -qq libusb-1.0-0 >/dev/null 2>&1) || { apt-get update -qq >/dev/null && apt-get install -y -qq libusb-1.0-0 >/dev/null; }
  else
    say "open3d needs the system library libusb-1.0, which is missing and cannot be installed from here."
    say "  Debian/Ubuntu: sudo apt-get install -y libusb-1.0-0     Fedora: sudo dnf install libusb1"
    say "  Arch: sudo pacman -S libusb     conda: conda install -c conda-forge libusb"
    say "then run this command again."
    exit 1
  fi
fi

# 1b. The test extra: a LaTeX engine, for the test that compiles the rendered suite.tex and paper.tex
# (tests/test_report_rules.py; it skips, saying so, without one). Never a reason to stop the install.
if [[ ",$extra," == *",test,"* ]] && ! command -v pdflatex >/dev/null; then
  if [ "$(id -u)" = 0 ] && command -v apt-get >/dev/null; then
    say "installing texlive-latex-base (pdflatex, for the LaTeX compile test) with apt-get"
    tex() { DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends texlive-latex-base >/dev/null 2>&1; }
    tex || { apt-get update -qq >/dev/null 2>&1 && tex; } \
      || say "texlive-latex-base did not install: the LaTeX compile test will skip"
  else
    say "no pdflatex here: the test that compiles the rendered .tex will skip. To run it, install a TeX engine:"
    say "  Debian/Ubuntu: sudo apt-get install -y --no-install-recommends texlive-latex-base"
    say "  Fedora: sudo dnf install texlive-latex     macOS: brew install --cask basictex     conda: conda install -c conda-forge texlive-core"
  fi
fi

# 2. The virtual environment.
if [ ! -x "$VENV/bin/python" ]; then
  say "creating $VENV"
  "$PYTHON" -m venv "$VENV"
fi
PIP="$VENV/bin/python -m pip"
stamp="$VENV/.bench-installed-$(cat pyproject.toml | sha1sum | cut -c1-12)-${extra:-run}"
if [ -f "$stamp" ] && "$VENV/bin/python" -c "import bench, torch, open3d" 2>/dev/null; then
  exit 0
fi

# 3. torch first: the CPU build pinned here unless another build is installed or chosen.
if [ "$TORCH_SPEC" != "skip" ] && ! "$VENV/bin/python" -c "import torch" 2>/dev/null; then
  say "installing $TORCH_SPEC (set TORCH_SPEC to choose another build, or TORCH_SPEC=skip)"
  $PIP install -q "$TORCH_SPEC"
fi

# 4. The package and the rest of its dependencies.
target="."
[ -n "$extra" ] && target=".[$extra]"
say "installing bench${extra:+[$extra]} into $VENV"
$PIP install -q -e "$target"
"$VENV/bin/python" -c "import open3d" >/dev/null
rm -f "$VENV"/.bench-installed-*-"${extra:-run}"
touch "$stamp"
