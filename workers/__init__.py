"""Ray workers: trainer actors that own simulator instances and run learners.

Knows Ray, never the web framework; never writes the coordinator's state.
"""
