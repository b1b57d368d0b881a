#!/usr/bin/env bash
# Installs Debian's Chromium for the viewer's browser tests (tests/test_viewer.py) when it is missing.
# Called by .ci/run; safe to run again (it does nothing when /usr/bin/chromium exists). Exits non-zero,
# with one line on stderr, when it cannot install (not root and no password-less sudo, or apt fails):
# the browser tests then skip and say why.
set -euo pipefail

if [ -x /usr/bin/chromium ]; then
    echo "setup_chromium: $(/usr/bin/chromium --version 2>/dev/null || echo chromium) is installed"
    exit 0
fi
SUDO=""
if [ "$(id -u)" -ne 0 ]; then
    if command -v sudo >/dev/null 2>&1 && sudo -n true 2>/dev/null; then
        SUDO="sudo -n"
    else
        echo "setup_chromium: cannot install chromium: not root and no password-less sudo" >&2
        exit 1
    fi
fi
export DEBIAN_FRONTEND=noninteractive
$SUDO apt-get update -q
$SUDO apt-get install -y -q chromium
echo "setup_chromium: installed $(/usr/bin/chromium --version 2>/dev/null || echo chromium)"
