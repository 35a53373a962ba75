"""Fault injection on real node processes: node faults, hostile input, the report of `lca-ros faults`.
Trials in :mod:`.trials`, the table in :mod:`.report`."""
