"""Fixed-seed learning test: the bundled quadruped learns to walk towards the target."""

import dataclasses
from pathlib import Path

import pytest

from darlei import config as cfg
from darlei.rl.evaluate import evaluate
from darlei.rl.runner import Runner
from darlei.threads import torch_threads

QUADRUPED = Path(__file__).resolve().parent.parent / "darlei" / "assets" / "quadruped.xml"
STEPS = 500_000
THRESHOLD = 0.6  # m/s, see the docstring


@pytest.mark.slow
def test_quadruped_walks_towards_target_after_500k_steps():
    """256 envs x 32 steps (the demo preset), 500k env steps, seed 0: ~25 s on an idle 2-core
    machine, ~90-135 s when other jobs share it.

    Measured with the rl_games-matching PPO (per-minibatch KL reference, docs/training.md):
    untrained policy: deterministic -0.004 to 0.005 m/s over whole 64-env episodes (it stands
    still for 1000 steps), stochastic -0.01 to 0.05 m/s in the first rollout; after 500k steps,
    seed 0 (this test): 0.80 m/s over the last 100k training steps, 1.20 m/s in the
    deterministic evaluation; seed 1: 0.88 / 1.21; seed 2: 0.40 / 0.41 (one seed of three
    learns late). THRESHOLD = 0.6 m/s is 0.2 m/s below seed 0's training speed and 0.6 below
    its evaluation, and 12x the fastest untrained measurement: the test fails when learning
    breaks and holds the fixed seed 0 with margin (raised from 0.4 m/s, which the previous
    PPO's 0.63-0.78 m/s had set). Those figures are float32; with the update's trunk in
    bfloat16 (ppo.cpu_bfloat16, on by default on AMX CPUs) seed 0 reaches 0.95 / 1.48 m/s, and
    seeds 1 and 2 (task seeded like the runner) 0.69 / 0.89 and 0.49 / 0.61.
    """
    from darlei.tasks.locomotion import LocomotionTask

    config = cfg.preset("demo")
    xml = QUADRUPED.read_text()
    with torch_threads(config.train.torch_threads):
        task = LocomotionTask(xml, config.task, 0)
        eval_task = LocomotionTask(xml, dataclasses.replace(config.task, num_envs=64), 7)
        try:
            runner = Runner(task, config.ppo, config.train, seed=0)
            before = evaluate(runner.net, eval_task, max_steps=config.task.episode_length)
            runner.train(STEPS)
            after = evaluate(runner.net, eval_task, max_steps=config.task.episode_length)
        finally:
            task.close()
            eval_task.close()
    first_rollout = runner.curve[0]["update_speed"]
    assert before["forward_speed"] < 0.1 and first_rollout < 0.1
    assert runner.forward_speed() > THRESHOLD, runner.curve[-1]
    assert after["forward_speed"] > THRESHOLD, after


LIMBS_THRESHOLD = 0.3  # m/s, see the docstring


@pytest.mark.slow
def test_limbs_network_learns_to_walk_towards_target():
    """The network over limb tokens (ppo.network=limbs, its defaults) on the same quadruped,
    preset and budget as the MLP above, seed 0: measured (AMD EPYC, float32) see
    docs/brain.md; LIMBS_THRESHOLD sits well below what seed 0 reaches and far above the
    untrained policy's standing still (under 0.1 m/s): the test fails when the network or
    its wiring into PPO stops learning."""
    from darlei.tasks.locomotion import LocomotionTask

    config = cfg.override(cfg.preset("demo"), ["ppo.network=limbs"])
    xml = QUADRUPED.read_text()
    with torch_threads(config.train.torch_threads):
        task = LocomotionTask(xml, config.task, 0)
        eval_task = LocomotionTask(xml, dataclasses.replace(config.task, num_envs=64), 7)
        try:
            runner = Runner(task, config.ppo, config.train, seed=0)
            before = evaluate(runner.net, eval_task, max_steps=config.task.episode_length)
            runner.train(STEPS)
            after = evaluate(runner.net, eval_task, max_steps=config.task.episode_length)
        finally:
            task.close()
            eval_task.close()
    print(f"limbs: training speed {runner.forward_speed():.3f}, evaluation "
          f"{after['forward_speed']:.3f} m/s")
    assert before["forward_speed"] < 0.1 and runner.curve[0]["update_speed"] < 0.1
    assert runner.forward_speed() > LIMBS_THRESHOLD, runner.curve[-1]
    assert after["forward_speed"] > LIMBS_THRESHOLD, after
