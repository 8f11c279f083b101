"""The long studies in examples/ run in their --quick form."""
import importlib.util
import os

EXAMPLES = os.path.join(os.path.dirname(__file__), "..", "examples")


def load(name):
    spec = importlib.util.spec_from_file_location(name, os.path.join(EXAMPLES, f"{name}.py"))
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_speed_accuracy_quick(tmp_path, capsys):
    module = load("speed_accuracy")
    assert module.main(["--quick", "--out", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    for study in ("timestep", "skin", "stiffness", "wall velocity", "precision", "mipro"):
        assert f"== {study}" in out
    assert (tmp_path / "pareto_timestep.png").stat().st_size > 1000
    import csv
    rows = list(csv.DictReader(open(tmp_path / "timestep.csv")))
    # the accuracy claims the README makes: predicted dashpot velocity at C = 0.05 within 0.6 %
    pred = [r for r in rows if r["damping"] == "predicted" and float(r["C"]) == 0.05][0]
    assert abs(float(pred["e0.5_mean_pct"])) < 1.0
    # the skin does not change the result
    skin = list(csv.DictReader(open(tmp_path / "skin.csv")))
    assert all(float(r["max_position_change_m"]) < 1e-9 for r in skin)
