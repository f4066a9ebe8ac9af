#!/usr/bin/env bash
# Create and bring up a virtual CAN interface for the hardware-in-the-loop tests.
#   sudo tools/setup-vcan.sh [NAME]      (default vcan0)
# Then run the vcan tier:  WAMCTL_VCAN=1 pytest tests/vcan
# Hosts without the vcan module (containers, some VMs: AF_CAN fails with errno 97) cannot run
# these tests; they skip with that reason.
set -euo pipefail
name=${1:-vcan0}
if ! modprobe vcan 2>/dev/null && ! grep -qw vcan /proc/modules 2>/dev/null; then
    echo "setup-vcan: the vcan kernel module is not available on this host" >&2
    exit 1
fi
if ! ip link show "$name" >/dev/null 2>&1; then
    ip link add dev "$name" type vcan
fi
ip link set "$name" txqueuelen 128
ip link set up "$name"
ip -details link show "$name"
