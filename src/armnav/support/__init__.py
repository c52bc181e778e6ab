"""What every layer may use: errors and warnings, field checks, atomic files, quoting,
TOML reading, progress, signals, the status of a run, statistics (the lowest layer).
"""
