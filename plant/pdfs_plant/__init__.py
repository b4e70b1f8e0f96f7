"""The reference plant (issue #4): the paper's 3-joint fish in MuJoCo, numpy + mujoco only
(and pdfs_core; never torch, pdfs_host or pdfs_train: tests/test_import_direction.py).

    from pdfs_plant import PlantParams, FishPlant, PlantBatch, FlowSpec, Cpg
"""
from .cpg import Cpg, action_to_gait, clamp_gait
from .flow import FlowSpec, FlowSpecError
from .gait import CycleRunner, CycleStats
from .model import FishPlant, PlantBatch, load_model
from .params import PlantParams
from .sensors import ImuModel, Tracker

__all__ = ["Cpg", "CycleRunner", "CycleStats", "FishPlant", "FlowSpec", "FlowSpecError", "ImuModel",
           "PlantBatch", "PlantParams", "Tracker", "action_to_gait", "clamp_gait", "load_model"]
