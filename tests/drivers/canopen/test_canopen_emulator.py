"""The CANopen DAQ emulator (durand) seen through plain python-can frames, as CiA 301/401 describe them — no
``canopen`` package on this side, so the emulator is checked against the standard and not against the master."""

from __future__ import annotations

import itertools
import struct
import time

import can
import pytest

from rig.core.errors import InputError
from rig.drivers.canopen import emulator as em
from rig.drivers.canopen.options import SHIPPED_EDS
from rig.plant.params import PlantParams

_ch = itertools.count()
N = em.DEFAULT_NODE_ID


def _recv(bus, cob_id, timeout_s=5.0):
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        msg = bus.recv(timeout=max(0.0, end - time.monotonic()))
        if msg is not None and msg.arbitration_id == cob_id:
            return msg
    raise AssertionError(f"no frame 0x{cob_id:03X} within {timeout_s} s")


def _sdo_upload(bus, index, sub):
    bus.send(can.Message(arbitration_id=0x600 + N, data=struct.pack("<BHB4x", 0x40, index, sub), is_extended_id=False))
    answer = _recv(bus, 0x580 + N).data
    assert answer[0] & 0xE0 == 0x40, f"SDO abort {bytes(answer).hex()}"  # expedited upload response
    return struct.unpack_from("<I", answer, 4)[0]


@pytest.fixture
def module():
    cfg = {"interface": "virtual", "channel": f"co-em-{next(_ch)}"}
    e = em.CANopenEmulator(cfg, PlantParams(), 1e-3, 100, 1, 0.0)
    bus = can.Bus(**cfg)
    e.start()
    yield e, bus
    e.stop()
    bus.shutdown()


def test_it_boots_beats_answers_sdo_and_sends_its_cia401_default_pdos_on_sync(module):
    e, bus = module
    assert _recv(bus, 0x700 + N).data[0] in (0x00, 0x7F)  # boot-up or a pre-operational heartbeat
    assert e.applied_command_v() == 0.0  # a module drives what its output object holds from power-up: 0 V
    assert _sdo_upload(bus, 0x1000, 0) == em.DEVICE_TYPE and _sdo_upload(bus, 0x1000, 0) & 0xFFFF == 401
    assert _sdo_upload(bus, 0x1018, 2) == em.PRODUCT_CODE and _sdo_upload(bus, 0x1018, 4) == em.DEFAULT_SERIAL
    assert _sdo_upload(bus, 0x1017, 0) == em.HEARTBEAT_MS
    bus.send(can.Message(arbitration_id=0, data=bytes((0x01, N)), is_extended_id=False))  # NMT start
    while _recv(bus, 0x700 + N).data[0] != 0x05:
        pass
    bus.send(can.Message(arbitration_id=0x080, data=b"", is_extended_id=False))
    tpdo2 = _recv(bus, 0x280 + N)  # CiA 401: TPDO2 carries analog inputs 1..4
    x_raw, pa_raw, pb_raw, ps_raw = struct.unpack("<4h", tpdo2.data)
    assert x_raw == pytest.approx(32767 / 2, abs=200)  # the piston starts mid-stroke
    assert ps_raw == em.volts_to_raw(PlantParams().ps_pa / em.PA_PER_V)
    assert 0 < pa_raw < 32767 and 0 < pb_raw < 32767
    # RPDO2: analog outputs 1..4, applied on reception; output 1 is the valve
    bus.send(can.Message(arbitration_id=0x300 + N, data=struct.pack("<4h", 26214, 0, 0, 0), is_extended_id=False))
    assert e.applied_command_v() == pytest.approx(8.0, abs=1e-3), (e.counts, e.outputs_raw, e.error)
    # leaving OPERATIONAL applies the output's error value (0x6443 mode 1, 0x6444 value: mid-scale by default)
    bus.send(can.Message(arbitration_id=0, data=bytes((0x80, N)), is_extended_id=False))
    assert e.applied_command_v() == pytest.approx(5.0, abs=1e-3)
    assert e.nmt_state() == "PRE_OPERATIONAL"


def test_the_shipped_eds_is_the_emulators_object_dictionary():
    # written by durand from the emulator's node: regenerate with
    #   python -c "from rig.drivers.canopen.emulator import emulator_eds; print(emulator_eds(), end='')" > FILE
    assert SHIPPED_EDS.read_text() == em.emulator_eds()


def test_sensor_raw_saturates_at_the_adc_rails():
    assert em.sensor_raw(0.0, (1e5, 1e5, 6e5), 0.2)[0] == 16384
    assert em.sensor_raw(0.15, (2e6, -1.0, 6e5), 0.2)[:3] == [32767, 32767, 0]


def test_a_bad_canopen_fault_is_one_error_naming_the_valid_kinds():
    assert em.parse_faults(["hbloss@10", "drop@5:4"]) == [em.Fault("hbloss", 10, 1), em.Fault("drop", 5, 4)]
    with pytest.raises(InputError, match=r"--fault 'stall@3'.*hbloss, emcy, nmtstop"):
        em.parse_faults(["stall@3"])
