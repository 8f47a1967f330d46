"""``swim run``: the whole paper on the built-in simulated benchmark, every stage cached on disk.

Stages (each a folder of ``OUT/stages/`` with a ``stage.json`` when finished, :class:`~swim.eval.stages.StageCache`):

1. ``humanvideo``: synthetic egocentric human videos (EPIC-KITCHENS layout, :mod:`swim.humanvideo`);
2. ``clips``: affordance clips extracted from them (:mod:`swim.extraction`);
3. ``affordance``: G trained on the clips; 4. ``pretrain``: W pre-trained on the clips (mode 0);
5. ``collect-<task>``: reward-free robot episodes in each of the six tasks, executing G (``collect-pix-<task>``:
   the same worlds with pixels uniform in the crop, for the pix agents);
6. ``rewards-<robot>``: goal-distance labels of every frame (:mod:`swim.agents.rewards`);
7. ``finetune-<robot>``: one joint W per robot (Franka tasks, Stretch tasks) from the pre-trained W;
   the other agents' W (:mod:`swim.agents.kinds`, :func:`swim.eval.stage_names.model`): ``mbrl-<robot>`` without human
   pre-training (MBRL-Affordance-joint), ``finetune-<task>`` / ``mbrl-<task>`` / ``mbrl-pix-<task>`` one per task;
8. ``deploy-<agent>-<task>``: ``trials`` trials per task and agent (``agents``; ``--table1`` runs all of them);
9. ``round<k>-*``: continual improvement: the evaluation's episodes join R_D, +50 iterations, evaluate again;
10. the report (``OUT/report``): results.json, table1.md (every agent beside the paper's Table 1), plots,
    imagined-vs-real rollouts, CEM proposals, index.html.
    results.json records the versions of the key packages (``settings.versions``) and what each part's
    precision resolved to (``precision``, from the stages' summaries; :mod:`swim.nn.precision`).

A rerun of the same command skips finished stages and resumes the unfinished one inside its folder
(checkpoints, episode-by-episode collection and trials).
"""

from __future__ import annotations

import json
import time
from pathlib import Path
from typing import Any, Callable, Mapping

import numpy as np

from swim.agents.kinds import AGENTS, KINDS
from swim.eval import stage_names as names
from swim.eval.run_config import RunConfig, collection_seed, robots_of, trial_seed
from swim.eval.stages import StageError
from swim.machine import package_versions

# The function-local imports below avoid no cycle (tests/test_import_cycles.py counts them as edges) and save no
# start-up time (building the CLI's parser imports torch and mujoco already): they move to the module's top with the
# stage functions that replace Pipeline's closures (issue 15).


class Pipeline:
    """The stages of ``swim run`` over one :class:`RunConfig` in ``out`` (see the module docstring)."""

    def __init__(self, config: RunConfig, out: str | Path, log: Callable[[str], None] = print,
                 fail_at: str | None = None) -> None:
        from swim.eval.stages import StageCache

        self.spec, self.cfg, self.out, self.log = config, config.seeded(), Path(out), log
        self.cache = StageCache(self.out / "stages", log)
        self.fail_at = fail_at  # tests: raise inside this stage, after its work, before it is marked done
        self._backend = None
        self._goals = None
        if config.features == "r3m" and not Path(config.r3m_weights).is_file():
            from swim.features import FeatureError
            from swim.features.r3m import missing_weights_message

            raise FeatureError(missing_weights_message(config.r3m_weights) + " (RunConfig.r3m_weights: --set r3m_weights=PATH)")

    # --- helpers ---------------------------------------------------------------------------------
    def stage(self, name: str, key: Mapping[str, Any], fn: Callable[[Path], Mapping[str, Any] | None]) -> dict[str, Any]:
        def run(folder: Path) -> Mapping[str, Any] | None:
            summary = fn(folder)
            if self.fail_at == name:
                raise RuntimeError(f"injected failure in stage {name}")
            return summary
        return self.cache.run(name, {"seed": self.cfg.seed, **key}, run)

    def backend(self):
        if self._backend is None:
            from swim.features import make_backend

            self._backend = make_backend(self.cfg.features, self.cfg.r3m_weights or None, input_size=self.cfg.feature_input_size)
        return self._backend

    def goals(self):
        if self._goals is None:
            from swim.agents.rewards import GoalCache

            self._goals = GoalCache()
        return self._goals

    def p(self, name: str) -> Path:
        return self.cache.path(name)

    def rel(self, path: Path | None) -> str:
        """A stage's input folder as the stage keys name it: relative to the run's stages (a run folder can move)."""
        if path is None:
            return "None"
        try:
            return str(Path(path).relative_to(self.cache.root))
        except ValueError:
            return str(path)

    # --- stages ----------------------------------------------------------------------------------
    def human_data(self) -> None:
        c = self.cfg

        def gen(folder: Path) -> dict:
            from swim.humanvideo.generate import generate

            s = generate(folder, c.human_clips, c.seed, c.humanvideo)
            return {k: s[k] for k in s if isinstance(s[k], (int, float, str))}

        self.stage(names.HUMANVIDEO, {"clips": c.human_clips, "cfg": c.humanvideo}, gen)

        def extract(folder: Path) -> dict:
            from swim.extraction.pipeline import run_extraction

            s = run_extraction(self.p(names.HUMANVIDEO), folder, c.extraction)
            if s["kept"] == 0:
                raise StageError(f"extraction kept no clip of {s['clips']} ({s['rejected']}); generate more human video")
            return {"kept": s["kept"], "clips": s["clips"], "rejected": s["rejected"]}

        self.stage(names.CLIPS, {"cfg": c.extraction}, extract)

    def train_affordance(self) -> None:
        def fn(folder: Path) -> dict:
            from swim.affordance.train import train

            return train(self.p(names.CLIPS), folder, self.cfg.affordance, log=self.log)

        self.stage(names.AFFORDANCE, {"cfg": self.cfg.affordance}, fn)

    def pretrain(self) -> None:
        def fn(folder: Path) -> dict:
            from swim.worldmodel.data import ClipSequences
            from swim.worldmodel.trainer import train

            job = self.cfg.pretrain
            r = train(job, ClipSequences(str(self.p(names.CLIPS)), job.model.image_size, job.train.clip_depth_range), folder)
            return {"step": r.step, **r.metrics, "precision": r.precision}

        self.stage(names.PRETRAIN, {"cfg": self.cfg.pretrain}, fn)

    def collect(self, actions: str = "affordance") -> dict[str, dict]:
        """Each task's reward-free episodes with G's proposals (``collect-<task>``) or, for the ``pix`` agents,
        with pixels uniform in the crop (``collect-pix-<task>``), in the same worlds."""
        from swim.affordance import load

        c, out = self.cfg, {}
        g = None
        for task in c.tasks:
            def fn(folder: Path, task: str = task) -> dict:
                nonlocal g
                from swim.agents.policy import AffordancePolicy, CropPolicy, collect_episodes

                if actions == "pix":
                    policy = CropPolicy(c.affordance.sample, region=c.agent.region)
                else:
                    g = g or load(self.p(names.AFFORDANCE))
                    policy = AffordancePolicy(g, region=c.agent.region)
                s = collect_episodes(task, policy, c.episodes_per_task, folder, seed=collection_seed(task, c.seed),
                                     image_size=c.image_size)
                return {k: v for k, v in s.items() if k != "new"}  # "new" counts one invocation's episodes: a resumed
                # stage would report fewer, and results.json would differ from an uninterrupted run's

            key = {"episodes": c.episodes_per_task, "image_size": c.image_size, "seed0": collection_seed(task, c.seed),
                   "region": c.agent.region}
            if actions == "pix":
                key.update(policy="pix", sample=c.affordance.sample)
            out[task] = self.stage(names.collection(task, actions), key, fn)
        return out

    def labels(self, roots: list[Path]) -> list[Path]:
        """Reward labels of each episode directory (one stage per directory, so a later round reuses them)."""
        out = []
        for root in roots:
            name = names.labels(root.relative_to(self.cache.root))

            def fn(folder: Path, root: Path = root) -> dict:
                from swim.agents.rewards import compute_labels

                compute_labels([root], self.backend(), folder, self.goals(), self.log)
                return {"episodes": len(list(root.glob("episode_*.npz")))}

            self.stage(name, {"root": self.rel(root), "features": self.cfg.features, "input": self.cfg.feature_input_size}, fn)
            out.append(self.p(name))
        return out

    def finetune(self, name: str, roots: list[Path], init: Path | None, iterations: int | None = None) -> Path:
        def fn(folder: Path) -> dict:
            from swim.agents.rewards import load_labels, reward_fn
            from swim.worldmodel.data import EpisodeSequences
            from swim.worldmodel.trainer import train

            job = self.cfg.finetune_job(iterations)
            labels = [r for root, lab in zip(roots, self.labels(roots)) for r in load_labels(lab, [root])]
            src = EpisodeSequences([str(r) for r in roots], job.model.image_size, job.train.seq_len, reward_fn(labels))
            r = train(job, src, folder, init=init)
            return {"step": r.step, **r.metrics, "precision": r.precision}

        job = self.cfg.finetune_job(iterations)
        self.stage(name, {"cfg": job, "roots": [self.rel(r) for r in roots], "init": self.rel(init)}, fn)
        return self.p(name)

    def make_agent(self, kind: str, model_dir: Path | None, episodes: list, g):
        from swim.agents.deploy import build_agent
        from swim.agents.sources import CropSource

        spec = KINDS[kind]
        source = CropSource(self.cfg.affordance.sample) if spec.actions == "pix" else g
        agent = build_agent(kind, episodes, self.cfg.agent, world_model=None if model_dir is None else str(model_dir),
                            affordance=source, features=None if spec.uses_world_model else self.backend())
        return agent.keep_pictures() if spec.uses_world_model else agent

    def deploy(self, name: str, kind: str, task: str, model_dir: Path | None, rd: list[Path], g, round_: int = 0) -> dict:
        seed0 = trial_seed(self.cfg.seed, round_, self.cfg.trials)

        def fn(folder: Path) -> dict:
            from swim.agents.deploy import run_trials
            from swim.data.episodes import EpisodeDataset, EpisodeWriter

            import shutil

            episodes = list(EpisodeDataset(*rd))
            shutil.rmtree(folder / "episodes", ignore_errors=True)  # trials of an interrupted attempt are redone
            agent = self.make_agent(kind, model_dir, episodes, g)
            writer = EpisodeWriter(folder / "episodes")
            res = run_trials(agent, task, self.cfg.trials, seed=seed0, image_size=self.cfg.image_size,
                             closed_loop=self.cfg.agent.closed_loop, on_trial=lambda i, ep: writer.append(ep))
            s = res.summary()
            s["prepare_seconds"] = agent.prepare_seconds
            p = res.first_plan
            if p is not None and p.proposals is not None:
                np.savez(folder / "first_plan.npz", proposals=p.proposals, scores=p.scores, plan=p.actions,
                         frame=res.episodes[0].rgb[0], goal=self.goals()(task, res.episodes[0].seed, self.cfg.image_size))
            return s

        key = {"kind": kind, "task": task, "model": self.rel(model_dir), "rd": [self.rel(r) for r in rd], "trials": self.cfg.trials,
               "agent": self.cfg.agent, "seed0": seed0}
        return self.stage(name, key, fn)

    # --- the whole run -----------------------------------------------------------------------------
    def run(self) -> Path:
        """Run (or resume) every stage in ``out``, held against a second run there; returns the report's page."""
        from swim.data.lock import claim

        with claim(self.out, "swim run"):
            self.spec.save(self.out / "config.json")
            return self._stages()

    def _stages(self) -> Path:
        from swim.affordance import load

        c = self.cfg
        start = time.perf_counter()
        self.human_data()
        self.train_affordance()
        self.pretrain()
        kinds = [KINDS[a] for a in c.agents]
        collected = self.collect()
        collected_pix = self.collect("pix") if any(k.actions == "pix" for k in kinds) else None
        g = load(self.p(names.AFFORDANCE))
        robots = robots_of(c.tasks)
        robot_of = {t: r for r, ts in robots.items() for t in ts}
        rd = {a: {t: [self.p(names.collection(t, a))] for t in c.tasks} for a in ("affordance", "pix")}
        models: dict[str, dict[str, Path]] = {}
        for kind in (k for k in kinds if k.uses_world_model):
            groups = robots if kind.world_model == "joint" else {t: [t] for t in c.tasks}
            for key, tasks in groups.items():
                roots = [r for t in tasks for r in rd[kind.actions][t]]
                self.labels(roots)
                models.setdefault(kind.name, {})[key] = self.finetune(names.model(kind, key), roots,
                                                                      self.p(names.PRETRAIN) if kind.pretrained else None)
        results: dict[str, dict[str, dict]] = {}
        for kind in kinds:
            for t in c.tasks:
                model = None
                if kind.uses_world_model:
                    model = models[kind.name][robot_of[t] if kind.world_model == "joint" else t]
                results.setdefault(kind.name, {})[t] = {"robot": robot_of[t], **self.deploy(
                    names.deploy(kind.name, t), kind.name, t, model, rd[kind.actions][t], g)}
        rd = rd["affordance"]
        continual = [self._round_summary(0, results["swim"])]
        for k in range(1, c.continual_rounds + 1):
            for t in c.tasks:
                rd[t] = rd[t] + [self.p(names.deploy("swim", t, k - 1)) / "episodes"]
            round_results = {}
            for robot, tasks in robots.items():
                roots = [r for t in tasks for r in rd[t]]
                self.labels(roots)
                models["swim"][robot] = self.finetune(names.model(KINDS["swim"], robot, k), roots, models["swim"][robot],
                                                      c.continual_iterations)
                for t in tasks:
                    round_results[t] = {"robot": robot, **self.deploy(names.deploy("swim", t, k), "swim", t, models["swim"][robot], rd[t], g, k)}
            continual.append(self._round_summary(k, {t: round_results[t] for t in c.tasks}))
        return self.report(results, continual, collected, models, time.perf_counter() - start, collected_pix)

    @staticmethod
    def _round_summary(k: int, per_task: Mapping[str, Mapping[str, Any]]) -> dict:
        return {"round": k, "success_rate": float(np.mean([r["success_rate"] for r in per_task.values()])),
                "per_task": {t: r["success_rate"] for t, r in per_task.items()}}

    def report(self, results: dict, continual: list, collected: dict, models: dict, seconds: float,
               collected_pix: dict | None = None) -> Path:
        from swim.data.episodes import EpisodeDataset
        from swim.eval.pictures import imagined_vs_real, proposals_on_frame
        from swim.eval.report import write_report
        from swim.worldmodel.trainer import load_model

        c = self.cfg
        pics_dir = self.out / "pictures"
        pictures = {}
        robots = robots_of(c.tasks)
        for robot, tasks in robots.items():
            t = tasks[0]
            eps = list(EpisodeDataset(self.p(names.deploy("swim", t)) / "episodes"))[:3]
            goals = [self.goals()(t, e.seed, c.image_size) for e in eps]
            path = imagined_vs_real(load_model(self.p(names.model(KINDS["swim"], robot))), eps, goals, pics_dir / f"rollouts_{robot}.png")
            pictures[path.name] = (path, f"{robot} / {t}: real frames of 3 trials with the goal image last (odd rows) and W's "
                                         "open-loop imagination of the executed plan from the first frame, then W's "
                                         "reconstruction of the goal (even rows).")
            fp = self.p(names.deploy("swim", t)) / "first_plan.npz"
            if fp.exists():
                with np.load(fp, allow_pickle=False) as z:
                    path = proposals_on_frame(z["frame"], z["proposals"], z["scores"], z["plan"], pics_dir / f"proposals_{t}.png",
                                              title=f"{t}: first mode-0 pixel of each CEM proposal (colour = score), chosen plan in white")
                    count = len(z["proposals"])
                pictures[path.name] = (path, f"{t}: the {count} initial CEM proposals (GMM + G) on the first frame of "
                                             "trial 0, coloured by their score through W; the executed plan's mode-0 pixels in white.")
        swim = results["swim"]
        results_json = {
            "title": f"swim run ({self._preset_name()}): SWIM on the simulated benchmark",
            "summary": (f"SWIM mean success over {len(swim)} tasks: {np.mean([r['success_rate'] for r in swim.values()]):.2f} "
                        f"({c.trials} trials each); baselines: " + ", ".join(
                            f"{k} {np.mean([r['success_rate'] for r in v.values()]):.2f}" for k, v in results.items() if k != "swim")
                        + f". G's crop: {c.agent.region.describe()['what']}."),
            "tasks": swim,
            "baselines": {k: v for k, v in results.items() if k != "swim"},
            "continual": continual,
            "collection": collected,
            **({"collection_pix": collected_pix} if collected_pix is not None else {}),
            "settings": {**self.spec.to_dict(), "versions": package_versions()},
            "precision": self._precisions(),
            "stand_ins": {"region": c.agent.region.describe()},
            "seeds": {"run": c.seed, "collection": {t: f"{collection_seed(t, c.seed)} + i" for t in c.tasks}, "deployment": f"100000 + 1000 * seed + round * {c.trials} + i",
                      "training": {"affordance": c.affordance.train.seed, "pretrain": c.pretrain.train.seed,
                                   "finetune": c.finetune.seed}},
            "timings": {**self.cache.timings, "total_this_invocation": seconds},
        }
        page = write_report(self.out / "report", results_json, pictures)
        self.log(f"report: {page}")
        return page

    def _precisions(self) -> dict[str, Any]:
        """What each part's precision resolved to, from the summaries of the stages that ran it (None: a stage
        made before precisions were recorded)."""
        parts = {"affordance_training": names.AFFORDANCE, "worldmodel_pretraining": names.PRETRAIN,
                 "worldmodel_finetuning": names.model(KINDS["swim"], next(iter(robots_of(self.cfg.tasks)))),
                 "planning": names.deploy("swim", self.cfg.tasks[0])}
        if "bc_affordance" in self.cfg.agents:
            parts["bc_features"] = names.deploy("bc_affordance", self.cfg.tasks[0])
        return {part: (self.cache.done(stage) or {}).get("summary", {}).get("precision") for part, stage in parts.items()}

    def _preset_name(self) -> str:
        for name in RunConfig.preset_names():
            preset = RunConfig.preset(name)
            if preset == self.spec:
                return name
            if preset.with_overrides({"agents": ",".join(AGENTS)}) == self.spec:
                return f"{name}, --table1"
        return "custom"


def load_results(out: str | Path) -> dict:
    """``OUT/report/results.json`` of a finished run."""
    from swim.errors import library_errors

    path = Path(out) / "report" / "results.json"
    with library_errors(StageError, path, f"rerun `swim run` on {out} to rewrite it"):
        return json.loads(path.read_text())
