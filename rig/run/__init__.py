"""One run: plan, session, the 1 kHz loop and its pacing, outcome, and the writers of the record (signals, journal,
telemetry).
"""
