"""The reference plant (issue #4): the paper's 3-joint fish in MuJoCo, numpy + mujoco only."""
from .flow import FlowSpec, FlowSpecError
from .model import FishPlant, PlantBatch, load_model
from .params import PlantParams
