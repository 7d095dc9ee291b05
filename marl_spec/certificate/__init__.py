"""A certificate without the true model: an upper confidence bound ε̄ on ε_min from samples.

``confidence`` builds confidence sets for every estimated pair that hold together with
probability ≥ 1 − p; ``robust_dp`` bounds J_j from below and j's best deviation from above over
those sets; ``certify`` puts them together into ε̄ and a verdict.
"""
