"""Run an exported agent in a loop on a robot: plan towards a goal image through W, execute, look, plan again.

    python examples/agent_on_robot.py AGENT --task cabinet --goal goal.png [--robot fake --frames FRAMES] [--trials 2]

AGENT is an agent folder (`swim agent export --run RUN --out AGENT`, or a run's RUN/agent); it is checked against
its sha256 manifest before anything is loaded. The default robot is the recording fake with a replay camera
(`swim robot frames --task cabinet --out FRAMES` records one), which moves nothing. Each trial replans every
`replan_every` executed steps from the frames so far, as quick and medium do. The same loop drives
`--robot franka` or `stretch` once the cell is set up (docs/real-robot.md), every command passing the safety limits.
`swim deploy --agent-dir AGENT --robot ...` runs the same loop and records the episodes.
"""

from __future__ import annotations

import argparse

from swim import agent as swim_agent
from swim.agents.deploy import closed_loop_episode
from swim.agents.perception import load_detector
from swim.hardware.backends import make_robot
from swim.hardware.camera import fit_image
from swim.hardware.detecting import with_detector
from swim.sim.tasks.base import get_task
from swim.video.frames import read_image


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("agent")
    p.add_argument("--task", required=True)
    p.add_argument("--goal", required=True, help="a photo of the goal from the robot's camera")
    p.add_argument("--robot", default="fake")
    p.add_argument("--frames", help="the replay camera's recording (with --robot fake)")
    p.add_argument("--objects", help="comma-separated names of the object to find (default: the simulated task's)")
    p.add_argument("--trials", type=int, default=2)
    args = p.parse_args()

    trained = swim_agent.load(args.agent)
    planner = trained.planner(args.task)  # W, R_D, G and the config the run deployed with
    robot = make_robot(args.robot, camera="replay" if args.frames else None, frames=args.frames,
                       image_size=trained.image_size)
    if trained.detector is not None:  # G looks where the detector boxes the task's object, from the camera's pixels
        names = tuple(args.objects.split(",")) if args.objects else get_task(args.task).objects
        robot = with_detector(robot, load_detector(trained.config.region.source, trained.detector), names)
    goal = fit_image(read_image(args.goal, "--goal"), trained.image_size)

    with robot:
        for trial in range(args.trials):
            # plan, execute replan_every steps, look, plan the rest again (at once after a grasp that held nothing)
            episode, plans = closed_loop_episode(robot, planner, seed=trial, goal=goal, task=args.task)
            print(f"trial {trial}: {len(plans)} plans, {episode.length} actions, outcomes {episode.step_outcomes}")


if __name__ == "__main__":
    main()
