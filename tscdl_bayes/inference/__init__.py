"""What the models share to fit and sample: SVI runs (``svi``), HMM and semi-Markov recursions (``hmm``, ``hsmm``),
stick-breaking, the Pyro mixtures' components (``mixture_components``), exact change-point partitions
(``partition``), conjugate updates (``conjugate``), the guide's families (``families``), and the scikit-learn
DP-GMM of the point estimate (``point_dpgmm``)."""
