"""One run: the model (the numeric form of a scenario), the closed loop of several arms,
the drivers, the outcome and the result records, and the online controller.
"""
