#!/usr/bin/env bash
# System packages synth's real-component tests drive: Debian's Chromium (BrowserEnv) and
# Xvfb, xdotool, pcmanfm, bubblewrap, dbus, at-spi2-core, python3-pyatspi (FilesEnv); qemu-user, whose
# emulated Intel CPU checks the numerics profile across CPU vendors (tests/test_numerics.py). Installs only
# what is missing; needs root (or sudo).
set -euo pipefail
need=()
command -v chromium >/dev/null 2>&1 || need+=(chromium)
command -v Xvfb >/dev/null 2>&1 || need+=(xvfb)
command -v xdotool >/dev/null 2>&1 || need+=(xdotool)
command -v qemu-x86_64 >/dev/null 2>&1 || need+=(qemu-user)
# FilesEnv: the file manager, its jail, its private D-Bus session and accessibility bus, and
# Debian's Python binding of AT-SPI (run by the env's reader under /usr/bin/python3).
command -v pcmanfm >/dev/null 2>&1 || need+=(pcmanfm)
command -v bwrap >/dev/null 2>&1 || need+=(bubblewrap)
command -v dbus-daemon >/dev/null 2>&1 || need+=(dbus)
[ -x /usr/libexec/at-spi-bus-launcher ] || need+=(at-spi2-core)
/usr/bin/python3 -c "import pyatspi" >/dev/null 2>&1 || need+=(python3 python3-pyatspi gir1.2-atspi-2.0)
if [ ${#need[@]} -eq 0 ]; then
  exit 0
fi
SUDO=""
[ "$(id -u)" -eq 0 ] || SUDO="sudo"
echo "installing system packages: ${need[*]}" >&2
$SUDO apt-get update -qq
DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq --no-install-recommends "${need[@]}" >/dev/null
