"""Experiments: batches of scenarios × agents × seeds, their reports, episode logs, and
the studies built on them (the fidelity guard, the shared study harness).
"""
