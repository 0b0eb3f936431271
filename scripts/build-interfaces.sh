#!/usr/bin/env bash
# Build the fluid_ros_interfaces message package (ament_cmake + rosidl) and install it.
#
#   scripts/build-interfaces.sh VENV [PREFIX]
#
# VENV: the Python environment whose interpreter builds it and whose packages provide
# ament_cmake and the rosidl generators (the pinned PyPI wheels of setup.py's "ros-wheels"
# extra, or a sourced ROS 2 install's, found through AMENT_PREFIX_PATH). PREFIX (default:
# VENV): where it installs, laid out as any ament prefix (lib/, lib/pythonX.Y/site-packages,
# share/fluid_ros_interfaces/msg); in VENV it is importable with nothing else set, since the
# wheels put VENV/lib on the library path. Nothing is written outside PREFIX and the build
# folder under it. A build of the same .msg files with the same generators is kept.
set -euo pipefail
root=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
venv=$(cd "${1:?usage: build-interfaces.sh VENV [PREFIX]}" && pwd)
prefix="${2:-$venv}"
mkdir -p "$prefix"
prefix=$(cd "$prefix" && pwd)
src="$root/fluid_ros_interfaces"
py="$venv/bin/python"

need() { command -v "$1" >/dev/null 2>&1; }
# cmake and a C/C++ compiler: through the machine's package manager where we may use it,
# else (cmake only) from PyPI into the venv; otherwise say what is missing.
if ! need cc || ! need c++ || ! need cmake; then
  if need apt-get && [ "$(id -u)" = 0 ]; then
    echo "build-interfaces: installing cmake, gcc, g++ (apt-get)" >&2
    { apt-get update -qq >/dev/null && apt-get install -y -qq cmake gcc g++ make >/dev/null; } \
      || echo "build-interfaces: apt-get could not install them" >&2
  fi
fi
if ! need cmake && ! [ -x "$venv/bin/cmake" ]; then
  "$py" -m pip install -q --disable-pip-version-check 'cmake>=3.20,<4' || true
fi
export PATH="$venv/bin:$PATH"
for tool in cmake cc c++; do
  need "$tool" || { echo "build-interfaces: '$tool' is missing: install cmake and a C/C++" \
    "compiler (Debian/Ubuntu: apt-get install cmake gcc g++ make), then run this again" >&2
    exit 1; }
done

# The ament prefixes to build against: a sourced ROS 2 install's, then the venv's wheels.
export AMENT_PREFIX_PATH="${AMENT_PREFIX_PATH:+$AMENT_PREFIX_PATH:}$venv"
pyver=$("$py" -c 'import sys; print(f"{sys.version_info[0]}.{sys.version_info[1]}")')

stamp="$prefix/share/fluid_ros_interfaces/build-stamp"
want=$(cat "$src/package.xml" "$src/CMakeLists.txt" "$src"/msg/*.msg \
       <("$py" -m pip freeze 2>/dev/null | grep -i -E '^(ros-|rosidl)') | sha256sum | cut -c1-16)
if [ -f "$stamp" ] && [ "$(cat "$stamp")" = "$want" ] \
   && [ -d "$prefix/lib/python$pyver/site-packages/fluid_ros_interfaces" ]; then
  exit 0
fi
build="$prefix/build/fluid_ros_interfaces"
rm -rf "$build"
mkdir -p "$build"
echo "build-interfaces: building fluid_ros_interfaces into $prefix" >&2
cmake -S "$src" -B "$build" -DCMAKE_BUILD_TYPE=Release -DBUILD_TESTING=OFF \
  -DCMAKE_INSTALL_PREFIX="$prefix" -DCMAKE_PREFIX_PATH="$AMENT_PREFIX_PATH" \
  -DPython3_EXECUTABLE="$py" -DPYTHON_INSTALL_DIR="lib/python$pyver/site-packages" \
  >"$prefix/build/fluid_ros_interfaces.log" 2>&1 \
  && cmake --build "$build" -j "$(nproc)" >>"$prefix/build/fluid_ros_interfaces.log" 2>&1 \
  && cmake --install "$build" >>"$prefix/build/fluid_ros_interfaces.log" 2>&1 \
  || { tail -40 "$prefix/build/fluid_ros_interfaces.log" >&2
       echo "build-interfaces: the build failed; the whole log: $prefix/build/fluid_ros_interfaces.log" >&2
       exit 1; }
echo "$want" >"$stamp"
