"""Pack what a finished ``swim run`` deploys into one agent folder (:mod:`swim.agent`): for each task the W,
R_D and config its deploy stage planned with, in the round chosen (the last by default), G and the detector."""

from __future__ import annotations

import json
import shutil
from datetime import datetime, timezone
from pathlib import Path
from typing import Any

from swim.agent.episodes import write_episodes
from swim.agent.folder import CARD, FORMAT, SPEC, VERSION, AgentFolderError
from swim.agents.kinds import KINDS
from swim.atomic import atomic_directory
from swim.data.episodes import EpisodeDataset
from swim.eval import stage_names as names
from swim.eval.run_config import RunConfig, robots_of
from swim.manifest import ManifestError, check_manifest, digest_of, write_manifest
from swim.detection.train import NAMES
from swim.training import checkpoint
from swim.training.contract import checkpoint_dir

#: the agents an agent folder can hold: those that plan through W with G's proposals (the pix and Cartesian agents
#: draw from the run's sample settings, the BC agents need a feature backend's weights)
EXPORTABLE = tuple(k for k, kind in KINDS.items() if kind.uses_world_model and kind.actions == "affordance")


def _stage(run: Path, name: str) -> dict[str, Any]:
    path = run / "stages" / name / "stage.json"
    if not path.is_file():
        raise AgentFolderError(f"{path.parent}: not a finished stage; finish the run first (`swim run` with its command "
                               "resumes it)")
    return json.loads(path.read_text())


def _rounds(run: Path, agent: str, tasks: tuple[str, ...]) -> list[int]:
    """The rounds in which ``agent``'s evaluation of every task finished."""
    found = []
    k = 0
    while all((run / "stages" / names.deploy(agent, t, k) / "stage.json").is_file() for t in tasks):
        found.append(k)
        k += 1
    return found


def _copy_weights(src: Path, dst: Path) -> None:
    """config.json and model.safetensors of the checkpoint in ``src`` (the optimiser state stays behind: a pickle)."""
    ck = checkpoint_dir(src)
    dst.mkdir(parents=True)
    for name in (checkpoint.CONFIG, checkpoint.WEIGHTS):
        if not (ck / name).is_file():
            raise AgentFolderError(f"{ck / name}: missing; the stage is incomplete: rerun `swim run` to finish it")
        shutil.copyfile(ck / name, dst / name)


def _up_to_date(out: Path, stamp: str) -> bool:
    """Whether ``out`` is an intact agent folder made from stages whose records digest to ``stamp``."""
    try:
        return json.loads((out / SPEC).read_text())["source"]["stamp"] == stamp and bool(check_manifest(out))
    except (OSError, ValueError, KeyError, TypeError, ManifestError):  # none yet, another version, damaged: rewrite it
        return False


def export_agent(run: str | Path, out: str | Path, *, agent: str = "swim", round_: int | None = None,
           replace: bool = False) -> Path:
    """Write the agent folder of ``agent`` in the finished run ``run`` to ``out``, as deployed in round ``round_``
    (None: the last evaluated); ``out`` must not exist unless ``replace``. Returns ``out``."""
    run, out = Path(run), Path(out)
    if agent not in EXPORTABLE:
        raise AgentFolderError(f"--agent {agent}: an agent folder holds one of {', '.join(EXPORTABLE)}")
    if not (run / "config.json").is_file():
        raise AgentFolderError(f"{run}: no config.json; not a `swim run` folder (for --seeds runs give one OUT/seed-S)")
    config = RunConfig.load(run / "config.json")
    if agent not in config.agents:
        raise AgentFolderError(f"{run}: ran {', '.join(config.agents)}, not {agent}; rerun it with --set agents=...,{agent}")
    rounds = _rounds(run, agent, config.tasks)
    if not rounds:
        raise AgentFolderError(f"{run}: {agent}'s trials have not finished in every task; finish the run first")
    k = rounds[-1] if round_ is None else round_
    if k not in rounds:
        raise AgentFolderError(f"--round {round_}: {run} evaluated {agent} in rounds {', '.join(map(str, rounds))}")
    if out.exists() and any(out.iterdir()) and not replace:
        raise AgentFolderError(f"{out}: exists and is not empty; remove it or choose another --out")
    robot_of = {t: r for r, ts in robots_of(config.tasks).items() for t in ts}
    stages = {t: _stage(run, names.deploy(agent, t, k)) for t in config.tasks}
    keys = {t: s["key"] for t, s in stages.items()}
    detectors = {k_.get("detector") for k_ in keys.values()}
    if len(detectors) != 1 or len({json.dumps(k_["agent"], sort_keys=True) for k_ in keys.values()}) != 1:
        raise AgentFolderError(f"{run}: the tasks' deploy stages used different agent settings or detectors; export "
                               "from one run")
    detector = detectors.pop()
    sources = sorted({names.AFFORDANCE, *([detector] if detector else []),
                      *(k_["model"] for k_ in keys.values()), *(Path(r).parts[0] for k_ in keys.values() for r in k_["rd"]),
                      *(names.deploy(agent, t, k) for t in keys)})
    stamp = digest_of([run / "stages" / n / "stage.json" for n in sources])
    if replace and _up_to_date(out, stamp):
        return out  # a rerun of a finished run: the folder already holds these stages' parts
    with atomic_directory(out) as tmp:
        _copy_weights(run / "stages" / names.AFFORDANCE, tmp / "affordance")
        if detector:
            _copy_weights(run / "stages" / detector, tmp / "detector")
            objects = checkpoint.read_state(checkpoint_dir(run / "stages" / detector))["extra"]["names"]
            (tmp / "detector" / NAMES).write_text(json.dumps(objects) + "\n")
        tasks = {}
        for t, key in keys.items():
            model = f"world_models/{key['model']}"
            if not (tmp / model).exists():
                _copy_weights(run / "stages" / key["model"], tmp / model)
            (tmp / "episodes").mkdir(exist_ok=True)
            data = EpisodeDataset(*[run / "stages" / r for r in key["rd"]])
            write_episodes(tmp / "episodes" / t, [data[i] for i in range(len(data)) if data.meta(i).get("task") == t])
            tasks[t] = {"robot": robot_of[t], "world_model": model, "episodes": f"episodes/{t}"}
        spec = {"format": FORMAT, "version": VERSION, "agent": agent, "image_size": config.image_size,
                "config": next(iter(keys.values()))["agent"], "affordance": "affordance",
                "detector": "detector" if detector else None, "tasks": tasks,
                "source": {"run": str(run.resolve()), "round": k, "stages": {t: names.deploy(agent, t, k) for t in tasks},
                           "stamp": stamp,
                           "exported": datetime.now(timezone.utc).isoformat(timespec="seconds")}}
        (tmp / SPEC).write_text(json.dumps(spec, indent=2, sort_keys=True) + "\n")
        (tmp / CARD).write_text(model_card(run, agent, k, stages))
        for part in [tmp / "affordance", *([tmp / "detector"] if detector else []), *(tmp / "world_models").iterdir()]:
            write_manifest(part)  # each part loads checked on its own too (swim.training.checkpoint)
        write_manifest(tmp)
    return out


def model_card(run: Path, agent: str, round_: int, stages: dict[str, dict[str, Any]]) -> str:
    """README.md of an agent folder: what it is, its success per task in the run's trials, and where that was measured."""
    results_path = run / "report" / "results.json"
    results = json.loads(results_path.read_text()) if results_path.is_file() else {}
    machine = results.get("machine", {})
    region = results.get("stand_ins", {}).get("region", {})
    rows = "\n".join(f"| {t} | {s['summary']['successes']} / {s['summary']['trials']} | {s['summary']['success_rate']:.2f} "
                     f"({s['summary']['ci95'][0]:.2f}-{s['summary']['ci95'][1]:.2f}) |" for t, s in stages.items())
    mean = sum(s["summary"]["success_rate"] for s in stages.values()) / len(stages)
    return f"""# {KINDS[agent].paper} agent, exported from `{run}` (round {round_})

{results.get('title', 'swim run')}. Deploy it with `swim deploy --agent-dir AGENT --task TASK` (add `--robot ...` on a
real one, docs/real-robot.md) or from Python with `swim.agent.load(AGENT).planner(TASK)`.

G's crop: {region.get('what', 'see agent.json: config.region')}{' (PRIVILEGED: simulator truth)' if region.get('privileged') else ''}.

Success in the run's own trials (worlds never used for collection or training; 95% Wilson intervals), mean {mean:.2f}:

| task | successes | rate |
|---|---|---|
{rows}

Measured on {machine.get('cpu', 'an unrecorded CPU')} ({machine.get('cores', '?')} cores, torch threads
{machine.get('torch_threads', '?')}); planning precision {results.get('precision', {}).get('planning', {}).get('resolved', 'see agent.json')}.
Every file is listed with its sha256 in manifest.json; `swim.agent.load` refuses a folder that differs.
"""
