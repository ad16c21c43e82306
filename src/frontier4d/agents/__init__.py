"""Exploration policies behind one protocol, looked up by name (see :mod:`frontier4d.agents.base`)."""

from frontier4d.agents.base import Policy, available_policies, make_policy, register_policy

__all__ = ["Policy", "available_policies", "make_policy", "register_policy"]
