"""Scripted pick-and-place demonstrations simulated in MuJoCo (``tscdl synth --task pick-place``).

``scene`` writes the MJCF model, ``script`` the phases and skill levels, ``sim`` runs and records one demo,
``worker`` renders in a child process, ``task`` draws the demos and writes the demo folder. MuJoCo (the ``sim``
extra) is imported only when a demo is simulated.
"""

from tscdl_bayes.data.manipulation.task import REPORT_SEEDS, TUNING_SEEDS, ManipulationTask, generate

__all__ = ["REPORT_SEEDS", "TUNING_SEEDS", "ManipulationTask", "generate"]
