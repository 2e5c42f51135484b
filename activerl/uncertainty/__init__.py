"""Uncertainty models; importing this package registers them."""

from activerl.uncertainty.protocol import UncertaintyDef, get_uncertainty_model, register

__all__ = ["UncertaintyDef", "get_uncertainty_model", "register"]
