"""One scored episode: reset the environment, run the agent, ask the goal checker."""

from __future__ import annotations

from ..knowledge.world import WorldKnowledge
from ..productions.memory import ProceduralMemory
from ..sim.goals import score_episode
from ..sim.types import Environment, ResetOptions
from .agent import ActionSource, Agent, EpisodeResult, StepRecord, Supervisor


def run_episode(
    env: Environment,
    scene: str,
    task: str,
    memory: ProceduralMemory,
    *,
    world: WorldKnowledge | None = None,
    source: ActionSource | None = None,
    supervisor: Supervisor | None = None,
    seed: int | None = None,
    agent_seed: int = 0,
    max_steps: int = 100,
    learn_utilities: bool = False,
    end_conditions: dict[str, str] | None = None,
    on_step=None,
    options: ResetOptions | None = None,
    score: bool = True,
    avoid_revisits: bool = True,
) -> EpisodeResult:
    """Run `task` once in `scene` (`options`: the environment's reset options). The goal
    checker reads the environment's ground truth after the agent has finished; nothing of
    it reaches the agent; `score=False` does not ask it (success stays None): training
    on the agent's own reward."""
    obs = env.reset(scene, seed, options=options)
    start = env.world_state()
    agent = Agent(memory, world, source=source, supervisor=supervisor, seed=agent_seed,
                  learn_utilities=learn_utilities, end_conditions=end_conditions,
                  on_step=on_step, avoid_revisits=avoid_revisits)
    result = agent.run(env, task, max_steps=max_steps, observation=obs)
    if score:  # the one success rule, the same as `cogagent eval`'s
        result.success = score_episode(task, result.ended_by, start,
                                       env.world_state())["success"]
    return result


def format_step(r: StepRecord) -> str:
    by = r.production or ("LLM" if r.llm else "-")
    outcome = "ok" if r.success else f"failed: {r.error}"
    return f"{r.step:3d} [{r.stack}] {by}: {r.action} -> {outcome}"
