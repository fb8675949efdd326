"""Where data enters: demonstrations, the demo-folder format, JIGSAWS, and the paper's synthetic task."""

from tscdl_bayes.data.demo import SKILL_WEIGHTS, Demonstration, DemoSet, normalise_skill

__all__ = ["Demonstration", "DemoSet", "SKILL_WEIGHTS", "normalise_skill"]
