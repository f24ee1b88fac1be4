# Trials on a kernel virtual CAN interface: the rig's SocketCAN path end to end, the DAQ emulator in another
# terminal, candump / cantools monitor beside them (README: "A bench, step by step").
#   sudo modprobe vcan && sudo ip link add dev vcan0 type vcan && sudo ip link set up vcan0
#   rig daq-emulator -i socketcan -c vcan0                       # terminal 1: the DAQ
#   rig run profiles/paper/sine_025hz.yaml --station profiles/stations/vcan0.yaml --realtime   # terminal 2
schema_version: 1
name: vcan0
description: SocketCAN vcan0 (kernel virtual CAN) with the DAQ emulator as a separate process
# the plant behind vcan0 is rig daq-emulator's: lockstep stays allowed for functional tests, and nothing asks to
# be armed (on any other SocketCAN interface the rig assumes a real cylinder)
simulated_plant: true
backend:
  name: can
  interface: socketcan
  channel: vcan0
# the emulator's cylinder is wherever the last run left it: each run first waits for it to rest, valve centred
start:
  kind: settle
  hold_s: 0.5
  timeout_s: 10
