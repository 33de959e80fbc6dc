"""One settings definition: the node's parameters, config/predictor.yaml and the core agree."""
import dataclasses

import yaml

from conftest import ROOT
from octnet_core.prediction import PredictionSettings


def _node_settings():
    import pytest

    pytest.importorskip("rclpy")
    from octnet_ros.predictor import PARAMETER_SETTINGS

    return PARAMETER_SETTINGS


def test_config_predictor_yaml_lists_every_parameter_with_its_default():
    params = yaml.safe_load((ROOT / "config/predictor.yaml").read_text())["predictor"]["ros__parameters"]
    fields = [f for cls in _node_settings() for f in dataclasses.fields(cls)]
    assert sorted(params) == sorted(f.name for f in fields)
    for f in fields:
        assert params[f.name] == f.default and type(params[f.name]) is type(f.default), f.name
        assert f.metadata["description"], f.name


def test_prediction_settings_are_part_of_the_node_settings():
    assert PredictionSettings in _node_settings()
