#!/usr/bin/env bash
# Install bctscan for the current user on Linux: a private venv, the launcher, the menu entry,
# and the udev rule that lets a non-root user talk to USB cameras.
# Usage: installers/linux/install.sh [PREFIX]   (default PREFIX: ~/.local)
set -euo pipefail
here=$(cd "$(dirname "$0")/../.." && pwd)
prefix=${1:-$HOME/.local}
venv="$prefix/share/bctscan/venv"
python3 -m venv "$venv"
"$venv/bin/pip" install -q --upgrade pip
"$venv/bin/pip" install -q "$here[gui,sim,postgres]"
mkdir -p "$prefix/bin" "$prefix/share/applications" "$prefix/share/icons/hicolor/scalable/apps"
ln -sf "$venv/bin/bctscan" "$prefix/bin/bctscan"
ln -sf "$venv/bin/bctscan-gui" "$prefix/bin/bctscan-gui"
sed "s|^Exec=.*|Exec=$prefix/bin/bctscan-gui|" "$here/installers/linux/bctscan.desktop" \
  > "$prefix/share/applications/bctscan.desktop"
cp "$here/assets/icons/bctscan.svg" "$prefix/share/icons/hicolor/scalable/apps/bctscan.svg"
echo "installed: $prefix/bin/bctscan and bctscan-gui"
echo "USB cameras: if 'bctscan gui' cannot open them, ask an administrator to install"
echo "  the libgphoto2 udev rules (Debian/Ubuntu: sudo apt install libgphoto2-6) and re-plug the cameras."
