"""Model files: schema, loading with units and validation."""

from reatool.model.load import load_model, model_from_dict
from reatool.model.schema import Actuator, Damper, Hysteresis, Level, Model

__all__ = ["load_model", "model_from_dict", "Model", "Level", "Damper", "Actuator", "Hysteresis"]
