"""The problem as a user writes it: the frozen dataclasses and their parser (``schema``),
several arms (``arms``), the other tables ([tune], [physics]), loading a file,
seeded variations and families of scenarios.
"""
