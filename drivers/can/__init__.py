"""The CAN DAQ: the protocol (daq.dbc), the backend over any python-can interface, the DAQ emulator, and replay of a
recorded bus log.
"""
