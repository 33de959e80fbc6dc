"""The launch file sets only parameters its nodes declare (launch_ros is not on PyPI: it cannot run here)."""
import ast
import re

import yaml

from conftest import ROOT

LAUNCH = ROOT / "launch/predictor.launch.py"


def _node_parameters(tree: ast.AST) -> dict[str, set[str]]:
    """Return the keys of each ``Node(executable=...)``'s parameter dicts in the launch file."""
    out: dict[str, set[str]] = {}
    for call in ast.walk(tree):
        if isinstance(call, ast.Call) and getattr(call.func, "id", None) == "Node":
            kw = {k.arg: k.value for k in call.keywords}
            keys = {k.value for d in ast.walk(kw["parameters"]) if isinstance(d, ast.Dict) for k in d.keys}
            out[kw["executable"].value] = keys
    return out


def test_the_launch_file_compiles_and_sets_only_declared_parameters():
    tree = ast.parse(LAUNCH.read_text(), str(LAUNCH))
    compile(tree, str(LAUNCH), "exec")
    params = _node_parameters(tree)
    assert set(params) == {"predictor", "map_publisher"}
    predictor = yaml.safe_load((ROOT / "config/predictor.yaml").read_text())["predictor"]["ros__parameters"]
    assert params["predictor"] <= set(predictor)
    declared = set(re.findall(r'declare_parameter\("(\w+)"', (ROOT / "octnet_ros/map_publisher.py").read_text()))
    assert params["map_publisher"] <= declared and params["map_publisher"]
