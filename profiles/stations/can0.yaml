# The bench: the DAQ node on can0 at 1 Mbit/s (the protocol needs it: 34 % bus load; 500 kbit/s would be 67 %).
#   sudo ip link set can0 up type can bitrate 1000000 restart-ms 100
#   rig run profiles/paper/sine_025hz.yaml --station profiles/stations/can0.yaml --realtime
schema_version: 1
name: can0
description: the DAQ on SocketCAN can0 at 1 Mbit/s
backend:
  name: can
  interface: socketcan
  channel: can0
  bitrate: 1000000
