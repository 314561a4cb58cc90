"""Resume: a killed suite continues with its own config; its finished cells are kept,
the others redone (their old runs tagged superseded)."""
from __future__ import annotations

import json
from dataclasses import dataclass, field
from typing import Any

from .log import log

#: config keys a resume takes from the command line; every other key comes from the suite
RESUME_LOCAL_KEYS = ("resume", "progress", "device", "workdir", "tracking_uri")
#: metrics of a cell run that are not part of its result row (training curves, fit figures)
NOT_RESULT = ("train/", "fit/", "val/", "time/fit_s")


def resumed_cfg(cfg: dict[str, Any], stored: dict[str, Any] | None, suite_id: str) -> dict[str, Any]:
    """The killed suite's own config, with the local keys of this command line."""
    if stored is None:
        log(f"resume: suite {suite_id} has no suite_config.json; using this command line's config")
        return cfg
    out = {**stored, **{k: cfg[k] for k in RESUME_LOCAL_KEYS if k in cfg}}
    differ = sorted(k for k in cfg if k not in RESUME_LOCAL_KEYS and k in stored and cfg[k] != stored[k])
    if differ:
        log(f"resume: keeping suite {suite_id}'s own {', '.join(differ)} (a resume finishes the same suite)")
    return out


def open_resumed(tracker, cfg: dict[str, Any]) -> tuple[str, dict[str, Any]]:
    """The suite id that ``resume=`` names (``last`` or an id) and its own config."""
    suite_id = tracker.last_suite() if cfg["resume"] == "last" else str(cfg["resume"])
    tracker.get_suite(suite_id)
    text = tracker.load_text(suite_id, "suite_config.json")
    return suite_id, resumed_cfg(cfg, json.loads(text) if text else None, suite_id)


@dataclass
class ResumeState:
    """Cells of a resumed suite: ``done`` key -> its logged result row; ``redo`` key -> old run ids."""

    done: dict[str, dict[str, float]] = field(default_factory=dict)
    redo: dict[str, list[str]] = field(default_factory=dict)

    @classmethod
    def of(cls, tracker, suite_id: str) -> "ResumeState":
        state = cls()
        for key, runs in tracker.cells(suite_id).items():
            finished = [c for c in runs if c.status == "FINISHED"]
            if finished:
                state.done[key] = {k: v for k, v in finished[0].metrics.items() if not k.startswith(NOT_RESULT)}
            else:  # killed (running when the suite died), or failed: redone, the old run superseded
                state.redo[key] = [c.run_id for c in runs]
        tracker.reopen_suite(suite_id)
        tracker.set_tags(suite_id, {"bench.error": ""})  # why it was killed no longer holds: it runs again
        log(f"resuming suite {suite_id}: {len(state.done)} finished cell(s) kept, {len(state.redo)} to redo")
        return state

    def supersede(self, tracker, key: str) -> None:
        for old in self.redo.get(key, []):
            tracker.set_tags(old, {"bench.superseded": "true"})
            if tracker.status(old) == "RUNNING":  # its process died without a word (SIGKILL, a crash, a lost machine)
                tracker.set_tags(old, {"bench.error": "killed: the suite's process ended while this cell ran (SIGKILL, "
                                                      "a crash or a lost machine); redone by the resume"})
                tracker.end(old, "KILLED")
