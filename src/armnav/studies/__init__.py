"""Many runs: the executor (process pools, budgets), batches, sweeps, tuning, planning
escape landmarks, and what the arm can reach.
"""
