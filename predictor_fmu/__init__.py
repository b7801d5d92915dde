"""Tremor predictor: BMFLC (thesis eq. 3.16-3.26), the predictor core with swappable
backends, the TremorPredictor FMU, and the ``predict-eval`` / ``bmflc-study`` commands.

Heavy modules (scipy, cvxpy, matplotlib) are imported inside the functions that need them.
"""
