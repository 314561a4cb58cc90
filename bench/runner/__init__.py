"""The one runner: datasets x methods -> fit (learned) -> evaluate -> metrics -> MLflow.

``run(cfg)`` is a plain function of a config mapping (the composed hydra config);
``bench run`` is a thin door in front of it. Read it in this order:

* :mod:`.plan`: every user mistake (unknown method or dataset, bad config key, missing
  data) is found, and every dataset built, before anything is written to the store;
* :mod:`.suite`: one parent run, then every (method, dataset) cell;
* :mod:`.cell`: one cell in its own child run (fit, evaluate, the teacher's output on
  the same pairs, metrics, artifacts);
* :mod:`.evaluate`: a method over a test split, one concatenated ``Registration``,
  and the per-pair table and metrics that follow;
* :mod:`.resume`: a killed suite continues where it stopped.
"""
from .evaluate import evaluate
from .plan import plan
from .suite import run

__all__ = ["evaluate", "plan", "run"]
