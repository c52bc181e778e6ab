"""The command line (``armnav run``, ``plan``, ``sweep``, ...): a thin layer over the API.
"""

from .commands import main  # noqa: E402,F401  (the console script of installs made before the layout move: armnav.cli:main)
