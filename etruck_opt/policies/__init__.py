"""Policies: the Policy protocol, built-in policies and loading by name or path."""
from .base import Decision, Policy  # noqa: F401
from .registry import load_policy, register_policy  # noqa: F401
