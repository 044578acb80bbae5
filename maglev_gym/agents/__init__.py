"""Controllers for MaglevEMS-v0 behind one small protocol (``maglev_gym.agents.base.Agent``).

>>> import gymnasium as gym
>>> from maglev_gym import agents
>>> env = gym.make("MaglevEMS-v0", plant="linear", load="steady")
>>> agent = agents.make("mpc-fd", env)            # or "pid", "mpc", "lqr", "lqr-fd"
>>> obs, info = env.reset(seed=0); agent.reset(seed=0)
>>> obs, reward, terminated, truncated, info = env.step(agent.act(obs, info))

``make`` hands the agent the env's ``ControlSpec`` only (``registry.CONTRACT``). The harness runs
each agent in its own process (``runner``, ``maglev_gym.evaluation.agent_process``).
"""

from maglev_gym.agents.base import Agent, Information, control_spec_of
from maglev_gym.agents.registry import agent_names, load_entry_point, make

__all__ = ["Agent", "Information", "agent_names", "control_spec_of", "load_entry_point", "make"]
