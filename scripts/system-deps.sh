#!/usr/bin/env bash
# System packages the tests need on a fresh Debian/Ubuntu machine: offscreen OpenGL for MuJoCo rendering, and
# libusb-1.0 for pyrealsense2 (the RealSense source; its PyPI wheels link it).
# Installs only what is missing; does nothing when not root or without apt-get.
set -euo pipefail
need=()
for pkg in libegl1 libegl-mesa0 libgl1-mesa-dri libgbm1 libusb-1.0-0; do
  dpkg -s "$pkg" >/dev/null 2>&1 || need+=("$pkg")
done
if [ ${#need[@]} -eq 0 ]; then exit 0; fi
if [ "$(id -u)" = 0 ] && command -v apt-get >/dev/null; then
  echo "== installing system packages: ${need[*]}"
  apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq "${need[@]}" >/dev/null
else
  echo "warning: missing system packages ${need[*]} (offscreen rendering or RealSense tests may be skipped)" >&2
fi
