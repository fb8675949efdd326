"""Pyro plumbing the Bayesian models share: SVI runs (``svi``), HMM recursions (``hmm``), stick-breaking."""
