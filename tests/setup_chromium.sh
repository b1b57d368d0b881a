#!/usr/bin/env bash
# Installs Debian's Chromium for the viewer's browser tests (tests/test_viewer.py) when it is missing.
# Called by the README's test command (which .ci/run runs), never by the tests themselves; safe to run
# again (it does nothing when /usr/bin/chromium exists). When it cannot install (not root and no
# password-less sudo, no apt, or apt fails) it says so on stderr and still exits 0, so that the test
# command goes on: the browser tests then skip and say why (under CI=true, as .ci/run sets, they fail).
set -uo pipefail

if [ -x /usr/bin/chromium ]; then
    echo "setup_chromium: $(/usr/bin/chromium --version 2>/dev/null || echo chromium) is installed"
    exit 0
fi
SUDO=""
if [ "$(id -u)" -ne 0 ]; then
    if command -v sudo >/dev/null 2>&1 && sudo -n true 2>/dev/null; then
        SUDO="sudo -n"
    else
        echo "setup_chromium: cannot install chromium (not root, no password-less sudo): browser tests will skip" >&2
        exit 0
    fi
fi
if ! command -v apt-get >/dev/null 2>&1; then
    echo "setup_chromium: no apt-get on this machine: browser tests will skip" >&2
    exit 0
fi
export DEBIAN_FRONTEND=noninteractive
if $SUDO apt-get update -q && $SUDO apt-get install -y -q chromium; then
    echo "setup_chromium: installed $(/usr/bin/chromium --version 2>/dev/null || echo chromium)"
else
    echo "setup_chromium: apt-get could not install chromium: browser tests will skip" >&2
fi
exit 0
