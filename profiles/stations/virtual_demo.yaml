# A bench without hardware: python-can's in-process virtual bus with the DAQ emulator (the simulated plant behind
# the bus) in the rig's own process. The whole CAN path, lockstep or --realtime, on any machine.
#   rig run profiles/paper/sine_025hz.yaml --station profiles/stations/virtual_demo.yaml
schema_version: 1
name: virtual_demo
description: virtual CAN bus with the DAQ emulator in-process (no hardware)
backend:
  name: can              # the rig's CAN backend; the interface below is python-can's
  interface: virtual
  channel: demo
  emulator: true
