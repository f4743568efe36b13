"""Optimizers for reinforcement learning with function approximation."""

from .td_lambda import TDLambda, Traces, td_lambda

__all__ = ["TDLambda", "Traces", "td_lambda"]
