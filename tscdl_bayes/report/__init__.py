"""Where results are written: evaluation against labels, plots, output files, and the ArviZ export."""
