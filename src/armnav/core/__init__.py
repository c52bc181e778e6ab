"""The pure math of one arm (paper Secs. II-IV, MATH.md sections 1-5, 8): kinematics, the
chain, clearances, the Lyapunov functions' NumPy face, speed limits, switching, the
closed loop of one mode.
"""
