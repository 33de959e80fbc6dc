"""The predictor's stable_windows (the default) beside a model whose windows draw from one stream.

Every shipped model's ``draws`` takes ``keys``; a model added without them (README, "Adding a
method") must still predict. A stand-in node checks what the predictor does at start-up (one
warning, the parameter set false) and when the parameter is set true at runtime (refused, with
the reason), as ``test_filter_info`` does for the filter info.
"""
import types

import pytest

pytest.importorskip("rclpy")
from rclpy.parameter import Parameter  # noqa: E402

from octnet_core.methods import default_model_path, load_model  # noqa: E402
from octnet_core.prediction import takes_keys  # noqa: E402
from octnet_ros.predictor import Predictor  # noqa: E402


class OneStream:
    """A model whose draws take no keys (the shipped nearest-map model's, without them)."""

    method = "one-stream"

    def __init__(self, model):
        self._model = model

    def draws(self, blocked, seed, temperature=None):
        return self._model.draws(blocked, seed, temperature)


class _Node:
    """What the predictor's stable_windows checks ask of the node: a model, parameters, a log."""

    def __init__(self, model, stable: bool):
        self.model, self.params, self.log = model, {"stable_windows": stable}, []

    def get_parameter(self, name):
        return types.SimpleNamespace(value=self.params[name])

    def set_parameters(self, params):
        self.params.update({p.name: p.value for p in params})

    def get_logger(self):
        return types.SimpleNamespace(warning=self.log.append)


@pytest.fixture(scope="module")
def nearest():
    return load_model(default_model_path().parent / "nearest-map.json")


def test_a_model_without_keyed_draws_turns_stable_windows_off_once_with_a_warning(nearest):
    assert takes_keys(nearest) and not takes_keys(OneStream(nearest))
    node = _Node(OneStream(nearest), True)
    Predictor._fit_stable_windows(node)
    assert node.params["stable_windows"] is False and len(node.log) == 1
    assert "one-stream model" in node.log[0] and "stable_windows is false" in node.log[0]
    for model, stable in ((nearest, True), (OneStream(nearest), False)):  # nothing to do: no change, no warning
        node = _Node(model, stable)
        Predictor._fit_stable_windows(node)
        assert node.params["stable_windows"] is stable and node.log == []


def test_stable_windows_set_true_at_runtime_is_refused_for_such_a_model(nearest):
    node = _Node(OneStream(nearest), False)
    refused = Predictor._check_parameters(node, [Parameter("seed", value=3), Parameter("stable_windows", value=True)])
    assert not refused.successful and "one-stream model draws from one stream" in refused.reason
    assert Predictor._check_parameters(node, [Parameter("stable_windows", value=False)]).successful
    assert Predictor._check_parameters(_Node(nearest, False), [Parameter("stable_windows", value=True)]).successful
