#!/usr/bin/env bash
# Create ./.venv (or $FLUID_ROS_VENV) and install fluid_ros with everything it needs.
#
# With a sourced ROS 2 install (ROS_DISTRO set and rclpy importable) the venv sees the
# distro's packages and rclpy/std_msgs are NOT installed from PyPI: pip must never replace
# a distro rclpy. Without ROS 2, the pinned PyPI wheels (setup.py extra "ros-wheels") are used.
# Then the message package fluid_ros_interfaces is built into the venv
# (scripts/build-interfaces.sh), unless a sourced workspace already has it.
set -euo pipefail
root=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
venv="${FLUID_ROS_VENV:-$root/.venv}"
py="${PYTHON:-python3}"
extras="test,bench,trial,live"   # everything: the tests use the trial and live extras too
if [ -n "${ROS_DISTRO:-}" ] && "$py" -c 'import rclpy' 2>/dev/null; then
  echo "setup-venv: using the ROS 2 $ROS_DISTRO install's rclpy" >&2
  [ -x "$venv/bin/python" ] || "$py" -m venv --system-site-packages "$venv"
else
  [ -x "$venv/bin/python" ] || "$py" -m venv "$venv"
  extras="$extras,ros-wheels"
fi
"$venv/bin/python" -m pip install -q --disable-pip-version-check --upgrade pip
"$venv/bin/python" -m pip install -q --disable-pip-version-check -e "$root[$extras]"
if ! "$venv/bin/python" -c 'from fluid_ros_interfaces.msg import PatientStep' 2>/dev/null \
   || [ -f "$venv/share/fluid_ros_interfaces/build-stamp" ]; then
  "$root/scripts/build-interfaces.sh" "$venv" >&2
fi
echo "$venv"
