"""Agents' trials from bags, as `tmaze analyze` and the study's report read them (docs/design.md
§10): each path is one agent, a bag (rosbag2 directory or .mcap file) or a directory of bags,
whose episodes are that agent's trials in name order. The agent is named after the `agent`
recorded in the bags' metadata by `tmaze demo` when all its bags agree and the names of all
paths differ, else after the path's directory name.
"""

from __future__ import annotations

import json
import sys
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from tmaze_sim.task_config import TaskConfig, task_config_from_dict

if TYPE_CHECKING:
    from tmaze_analysis.records import TrialArrays


def bag_paths(path: Path) -> list[Path]:
    """The bags an argument names: itself if it is a bag (a .mcap file, or a directory with
    metadata.yaml or .mcap files), else its subdirectories that are bags, in name order
    (tmaze_analysis.bag.reader.bags_in: stray .mcap files beside them are not read)."""
    from tmaze_analysis.bag.reader import bags_in

    return bags_in(path)


def agent_name(path: Path, trials: Sequence[TrialArrays]) -> str | None:
    """The agent recorded in the bags' metadata when they all name the same one."""
    names = {str(t.metadata.get("agent")) for t in trials if t.metadata.get("agent") is not None}
    if len(names) > 1:
        print(
            f"tmaze analyze: {path} holds bags of agents {sorted(names)}; analysed as one agent",
            file=sys.stderr,
        )
    return names.pop() if len(names) == 1 and all("agent" in t.metadata for t in trials) else None


def load_agents(
    paths: Sequence[Path], n_train: int, progress: bool = True, namespace: str = ""
) -> dict[str, list[TrialArrays]]:
    """{agent: trials} of each argument's bags (see the module docstring; their topics under
    `namespace`), checked."""
    from tqdm import tqdm

    from tmaze_analysis.bag import read_bag

    listed = [(p, bag_paths(p)) for p in paths]
    bar = tqdm(
        total=sum(len(b) for _, b in listed), desc="reading bags", unit="bag", disable=not progress
    )
    loaded: list[tuple[Path, list[TrialArrays]]] = []
    with bar:
        for path, bags in listed:
            trials = []
            for bag in bags:
                trials.extend(read_bag(bag, namespace=namespace))
                bar.update(1)
            loaded.append((path, trials))
    found = [agent_name(p, trials) for p, trials in loaded]
    named = [n for n in found if n is not None]
    if len(named) < len(found) or len(set(named)) < len(named):
        named = [p.resolve().name for p, _ in loaded]
    if len(set(named)) < len(named):
        raise ValueError(f"agents need distinct directory names, got {named}")
    agents = {}
    for name, (path, trials) in zip(named, loaded, strict=True):
        if len(trials) <= n_train:
            raise ValueError(
                f"{path}: {len(trials)} trials; agent {name!r} needs more than --train "
                f"{n_train} (those build the references, the rest are tested)"
            )
        if incomplete := sum(not t.complete for t in trials):
            print(
                f"tmaze analyze: {path}: {incomplete} of {len(trials)} trials have no "
                "episode_end (cut short); their fitness is unknown",
                file=sys.stderr,
            )
        agents[name] = trials
    return agents


def recorded_genomes(trials_by_agent: Mapping[str, Sequence[Any]]) -> dict[str, np.ndarray]:
    """Each agent's genome where its bags name one (`tmaze demo` records the file and its
    SHA-256) that still exists with that hash; an agent without one is named on stderr (its
    reactive controls that need the network, the state-reset twin, are left out)."""
    import hashlib

    from tmaze_controller.genome import load_genome

    out: dict[str, np.ndarray] = {}
    for agent, trials in trials_by_agent.items():
        named = {(t.metadata.get("genome"), t.metadata.get("genome_sha256")) for t in trials}
        path, sha = next(iter(named)) if len(named) == 1 else (None, None)
        found = bool(path and sha) and Path(str(path)).is_file()
        if found and hashlib.sha256(Path(str(path)).read_bytes()).hexdigest() == sha:
            out[agent] = load_genome(str(path))
            continue
        print(
            f"tmaze analyze: {agent}: its bags name no genome file that is still there unchanged; "
            "no state-reset twin or paired memory test for it",
            file=sys.stderr,
        )
    return out


def recorded_task(trials_by_agent: Mapping[str, Sequence[Any]]) -> TaskConfig:
    """The task the bags were recorded in (`tmaze demo` writes it; bags from before: the
    default); a ValueError where they disagree."""
    tasks = {
        json.dumps(t.metadata.get("task"), sort_keys=True)
        for trials in trials_by_agent.values()
        for t in trials
    }
    if len(tasks) > 1:
        raise ValueError("the bags were recorded in different tasks; analyse them apart")
    return task_config_from_dict(json.loads(tasks.pop()) if tasks else None)
