"""Reward terms, their registry and the composite reward built from rewards.yaml."""

from sicontrol.rewards.registry import (TERMS, CompositeReward, RewardConfig, TermParams,
                                        load_rewards, parse_rewards, register_term, resolve_rewards)
from sicontrol.rewards import terms as _terms  # noqa: F401 - registers the built-in terms

__all__ = ["TERMS", "CompositeReward", "RewardConfig", "TermParams", "load_rewards", "parse_rewards",
           "register_term", "resolve_rewards"]
