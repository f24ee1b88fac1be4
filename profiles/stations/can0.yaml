# The bench: the DAQ node on can0 at 1 Mbit/s (the protocol needs it: 34 % bus load; 500 kbit/s would be 67 %).
#   sudo ip link set can0 up type can bitrate 1000000 restart-ms 100
#   rig daq ping --station profiles/stations/can0.yaml           # is the DAQ there? (nothing moves)
#   rig run profiles/paper/sine_025hz.yaml --station profiles/stations/can0.yaml --realtime
# A real cylinder: every run needs --realtime, and asks to be armed (or --yes where there is no terminal).
schema_version: 1
name: can0
description: the DAQ on SocketCAN can0 at 1 Mbit/s
backend:
  name: can
  interface: socketcan
  channel: can0
  bitrate: 1000000
# before each run: the valve centred until the piston and both chambers have settled (a suite's cases start at
# rest); kind: home moves the piston to where each run's reference starts first
start:
  kind: settle
  hold_s: 0.5
  timeout_s: 10
  position_tol_m: 0.0002
  pressure_tol_pa: 2000
