"""What a person or a robot toolchain reads of a run: figures, animations, URDF and joint
trajectories, and the output folders they are written to.
"""
