# A CANopen bench without hardware: python-can's in-process virtual bus with the rig's CANopen DAQ emulator (a
# CiA 401 analog I/O module, node 5, with the simulated plant wired to it) in the rig's own process.
#   rig run profiles/paper/sine_025hz.yaml --station profiles/stations/canopen_demo.yaml
# For a module of your own: its EDS (or DCF), its node id, and where each sensor and the valve are wired (the
# channels' objects) with their calibration from raw values to SI (docs/canopen.md).
schema_version: 1
name: canopen_demo
description: virtual CAN bus, CANopen CiA 401 DAQ emulator in-process (no hardware)
backend:
  name: canopen
  interface: virtual
  channel: canopen-demo
  emulator: true
  node_id: 5
  eds: rig_daq401.eds        # shipped with the rig: the emulator's object dictionary
  pdo: configure             # the rig maps TPDO1 (the inputs, every SYNC) and RPDO1 (the valve) by SDO
  heartbeat_ms: 100          # the node's heartbeat; one older than heartbeat_timeout_ms (250) ends the run
  on_end: pre-operational    # after the valve's safe command, the node leaves OPERATIONAL
  channels:
    # the emulator's wiring: a potentiometer across the 0.2 m stroke on AI1 (0-10 V = 0..32767), 0-10 bar
    # absolute transducers on AI2-4, the valve on AO1 (0..32767 = 0-10 V)
    x_m:
      source: "0x6401:1"
      calibration: {gain: 6.103701895199438e-06, offset: -0.1}   # 0.2 m / 32767 per count, 0 mid-stroke
      limits_raw: [1, 32766]  # a potentiometer at a rail is a sensor fault
    pa_pa:
      source: "0x6401:2"
      calibration: {gain: 30.518509475997192, offset: 0.0}       # 1 MPa / 32767 per count
      limits_raw: [1, 32766]
    pb_pa:
      source: "0x6401:3"
      calibration: {gain: 30.518509475997192, offset: 0.0}
      limits_raw: [1, 32766]
    ps_pa:
      source: "0x6401:4"
      calibration: {gain: 30.518509475997192, offset: 0.0}
    u_v:
      source: "0x6411:1"
      range: 0-10V
      raw: [0, 32767]
