#!/bin/sh
# SocketCAN vcan0 for the HIL bench on a Linux machine (docs/hil.md, "Running on vcan0").
#
#   sudo hil/vcan.sh up      # load vcan, create vcan0 (classic CAN, MTU 16), bring it up
#   sudo hil/vcan.sh down    # remove vcan0
#   hil/vcan.sh status       # show it
#
# Then run the bench with hil/bench_vcan.toml and the gateway with [can] interface = "socketcan",
# channel = "vcan0" (`uvms hil gateway-config SCENARIO --bench hil/bench_vcan.toml`). vcan0 is local to
# the machine: frames never leave it. Needs the vcan kernel module (not available on every kernel:
# `modprobe vcan` fails where SocketCAN is missing, e.g. in some containers and VMs).
set -eu
IFACE="${VCAN_IFACE:-vcan0}"
case "${1:-}" in
  up)
    modprobe vcan 2>/dev/null || true
    if ! ip link show "$IFACE" >/dev/null 2>&1; then
      ip link add dev "$IFACE" type vcan
    fi
    ip link set "$IFACE" mtu 16      # classic CAN frames only (the gateway does not use CAN FD)
    ip link set up "$IFACE"
    ip -details link show "$IFACE"
    ;;
  down)
    if ip link show "$IFACE" >/dev/null 2>&1; then
      ip link set down "$IFACE"
      ip link delete "$IFACE"
    fi
    ;;
  status)
    ip -details -statistics link show "$IFACE"
    ;;
  *)
    echo "usage: $0 up|down|status   (interface: \$VCAN_IFACE, default vcan0)" >&2
    exit 2
    ;;
esac
