"""Held-out single-joint simulator and data-set generator for the discrepancy workflow.

Written from the physics (see ``README.md`` here), with no import of ``planner``: it checks the
project's identification from outside, so it must not share the project's kernels.
"""
