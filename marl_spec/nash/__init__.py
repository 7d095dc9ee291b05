"""Verification side of HIGHNASHSEARCH (§6.5): reward machines, punishment games, min-max."""

from .reward_machine import RewardMachine, reward_machine

__all__ = ["RewardMachine", "reward_machine"]
