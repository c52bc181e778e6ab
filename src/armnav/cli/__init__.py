"""The command line (``armnav run``, ``plan``, ``sweep``, ...): a thin layer over the API.
"""
