"""A patrol adversary in Python: "follow the crowd".

It counts the opponent's discrete actions (from `observe`) and plays each action with
probability proportional to (count + 1): in matching pennies, as the matcher, that is a best
response to an opponent that favours one side. It fits any discrete action space and refuses
boxes. Built with componentize-py (see build.sh); it imports nothing.
"""

import math

from componentize_py_types import Err
from wit_world import exports
from wit_world.exports import agent


class Agent(exports.Agent):
    def __init__(self):
        self.obs_size = 1
        self.n = 2
        self.counts = [0] * self.n

    def describe(self) -> agent.Spec:
        return agent.Spec(
            name="python-follow-the-crowd",
            obs_size=self.obs_size,
            action_space=agent.ActionSpace_Discrete(self.n),
        )

    def fit(self, obs_size: int, action_space: agent.ActionSpace) -> None:
        if not isinstance(action_space, agent.ActionSpace_Discrete) or action_space.value < 1:
            raise Err("python-follow-the-crowd plays discrete action spaces only")
        if action_space.value > 4096:
            raise Err("python-follow-the-crowd plays at most 4096 actions")
        self.obs_size = obs_size
        self.n = action_space.value
        self.counts = [0] * self.n

    def reset(self, seed: int) -> None:
        pass

    def act(self, observation: list) -> agent.Distribution:
        return agent.Distribution_Categorical([math.log(c + 1.0) for c in self.counts])

    def observe(self, reward: float, opponent_action, done: bool) -> None:
        if isinstance(opponent_action, agent.Action_Discrete) and 0 <= opponent_action.value < self.n:
            self.counts[opponent_action.value] += 1
