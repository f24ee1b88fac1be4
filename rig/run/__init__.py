"""One run: plan, session, the 1 kHz loop and its pacing, the signal layout, outcome, and the writers of the record
(signals, journal, telemetry) with their helper processes.
"""
