"""Where data enters: demonstrations, the demo-folder format, JIGSAWS, and the paper's synthetic task."""

from tscdl_bayes.data.demo import SKILL_WEIGHTS, Demonstration, DemoSet, normalise_skill
from tscdl_bayes.data.folder import read_demo_folder, write_demo_folder
from tscdl_bayes.data.jigsaws import read_jigsaws
from tscdl_bayes.data.load import detect_format, load_demos

__all__ = [
    "Demonstration",
    "DemoSet",
    "SKILL_WEIGHTS",
    "normalise_skill",
    "load_demos",
    "detect_format",
    "read_demo_folder",
    "write_demo_folder",
    "read_jigsaws",
]
