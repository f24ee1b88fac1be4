# The rig's own DAQ protocol (drivers/can/daq.dbc) as a DBC mapping: the same device as virtual_demo.yaml, through
# the dbc backend instead of the can backend's fast path. A run gives byte-identical signals (tested): what a
# mapping of your own device looks like when its DBC has SYNC-style counters, checksums and a watchdog bit.
#   rig run profiles/paper/sine_025hz.yaml --station profiles/stations/dbc_daq.yaml
schema_version: 1
name: dbc_daq
description: virtual CAN bus, the rig's DAQ protocol as a DBC mapping, DAQ emulator in-process (no hardware)
backend:
  name: dbc
  interface: virtual
  channel: dbc-daq
  emulator: true
  dbc: daq.dbc
  trigger: sync
  sync_message: SYNC                # its sync_counter: the tick mod 256
  heartbeat_message: DAQ_HEARTBEAT
  max_age_ticks: 3
  inputs:
    SENSOR: {counter: counter, counter_kind: sync, checksum: checksum, checksum_rule: rig}
  trip_on: {SENSOR.status_watchdog: 1}   # the DAQ centred the valve after missing commands
  command:
    message: VALVE_CMD
    fixed: {enable: 1}
    counter: counter
    checksum: checksum
    checksum_rule: rig
  channels:
    x_m: {source: SENSOR.position_mm, calibration: {gain: 0.001, offset: 0.0}}
    pa_pa: {source: SENSOR.pa_kpa, calibration: {gain: 1000.0, offset: 0.0}}
    pb_pa: {source: SENSOR.pb_kpa, calibration: {gain: 1000.0, offset: 0.0}}
    u_v: {source: VALVE_CMD.u_v, range: 0-10V, raw: [0, 10]}
