"""Exploration policies behind one protocol, looked up by name (see :mod:`frontier4d.policies.registry`)."""

from frontier4d.policies.registry import Policy, available_policies, make_policy, register_policy

__all__ = ["Policy", "available_policies", "make_policy", "register_policy"]
