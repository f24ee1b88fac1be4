# A DBC-mapped bench without hardware: a made-up third-party analog I/O box that speaks its own DBC
# (drivers/can/demo_io.dbc: other IDs, signal names and units than the rig's daq.dbc), emulated in the rig's process
# on python-can's virtual bus, the simulated plant wired to it.
#   rig run profiles/paper/sine_025hz.yaml --station profiles/stations/dbc_demo.yaml
# For a device of your own: its DBC, which message the rig sends to trigger a sample (or trigger: free), which
# signals carry the sensors and the valve, and their calibration from the device's values to SI.
schema_version: 1
name: dbc_demo
description: virtual CAN bus, a DBC-mapped analog I/O box (demo_io.dbc) emulated in-process (no hardware)
backend:
  name: dbc
  interface: virtual
  channel: dbc-demo
  emulator: true
  dbc: demo_io.dbc              # shipped with the rig; a file beside this station, or a path, for your own
  trigger: sync                 # the rig sends IO_TRIGGER every tick; the box samples and answers IO_ANALOG_IN
  sync_message: IO_TRIGGER
  heartbeat_message: IO_STATUS  # awaited before the first tick
  max_age_ticks: 3              # three ticks without a fresh sample end the run ERROR
  inputs:
    IO_ANALOG_IN: {counter: alive, counter_kind: alive, checksum: crc, checksum_rule: xor8}
  command:
    message: IO_ANALOG_OUT
    fixed: {enable: 1}
    counter: alive
    checksum: crc
    checksum_rule: xor8
  channels:
    # the box's wiring: a potentiometer across the 0.2 m stroke on a 16-bit input, 0-10 bar absolute
    # transducers read in volts, the valve on a ±10 V output
    x_m:
      source: IO_ANALOG_IN.pot_counts
      calibration: {gain: 3.0518043793392844e-06, offset: -0.1}   # 0.2 m / 65535 per count, 0 mid-stroke
      limits_raw: [1, 65534]          # a potentiometer at a rail is a sensor fault
    pa_pa:
      source: IO_ANALOG_IN.pa_volts
      calibration: {points: [[0.0, 0.0], [10.0, 1.0e6]]}        # two points: 0 V = 0 bar, 10 V = 10 bar
    pb_pa:
      source: IO_ANALOG_IN.pb_volts
      calibration: {points: [[0.0, 0.0], [10.0, 1.0e6]]}
    u_v:
      source: IO_ANALOG_OUT.valve_volts
      range: ±10V
      raw: [-10, 10]                  # u_v 0 V is -10 V on the valve, 5 V (centred) is 0 V
