#!/usr/bin/env bash
# System packages the GUI tests need (a real X server for the VTK view, Qt's xcb libraries).
# Installs the missing ones when run as root with apt-get; otherwise says in one line what to
# install and exits 0 (the GUI tests then skip with the same advice; everything else runs).
set -u
pkgs=(xvfb xauth libxcb-icccm4 libxcb-keysyms1 libxcb-image0 libxcb-render-util0
      libxcb-xinerama0 libxcb-xkb1 libxkbcommon-x11-0 libxcb-randr0 libxcb-shape0
      libxcb-cursor0 libgl1 libegl1 libxrender1 libdbus-1-3 libfontconfig1 "$@")
command -v dpkg >/dev/null 2>&1 || { echo "system-deps: not a Debian/Ubuntu system; install Xvfb and Qt's xcb libraries yourself for the GUI tests"; exit 0; }
missing=()
for p in "${pkgs[@]}"; do dpkg -s "$p" >/dev/null 2>&1 || missing+=("$p"); done
[ ${#missing[@]} -eq 0 ] && exit 0
if [ "$(id -u)" = 0 ] && command -v apt-get >/dev/null 2>&1; then
  echo "system-deps: installing ${missing[*]}"
  export DEBIAN_FRONTEND=noninteractive
  apt-get update -qq && apt-get install -y -qq "${missing[@]}" >/dev/null && exit 0
  echo "system-deps: apt-get could not install ${missing[*]}; the GUI tests will be skipped"
else
  echo "system-deps: missing ${missing[*]}; run 'sudo apt-get install ${missing[*]}' for the GUI tests (they are skipped without them)"
fi
exit 0
