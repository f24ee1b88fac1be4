"""The CANopen DAQ: the rig as CiA 301 master of a CiA 401 analog I/O module (``canopen`` package), its options and
calibrated channels, and the CiA 401 module emulator on an independent responder stack (``durand``).
"""
