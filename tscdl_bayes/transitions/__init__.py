"""The transition-state stage, shared by every change-point model: clustering, pruning, intervals, jackknife."""
