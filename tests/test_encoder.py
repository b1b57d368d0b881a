"""The joint sensors (``[encoder]``): the reading's quantization and noise against their definitions, the filtered
difference against a NumPy filter of the logged reading, the compiled period and the reference path giving the same
run, and the controller acting on the reading, not on the plant's state."""

from __future__ import annotations

import numpy as np
import pytest

from rbfcontrol.scenario.build import build
from rbfcontrol.scenario.overrides import apply_overrides
from rbfcontrol.scenario.scenario import Scenario

DT_S = 1e-3


def _run(overrides: dict[str, object], *, name: str = "paper-tuned", controller: str | None = None,
         fused: bool = True, duration_s: float = 1.0) -> dict[str, np.ndarray]:
    sc = apply_overrides(Scenario.load(name), overrides).with_overrides(duration_s=duration_s)
    run = build(sc, controller).loop(fused=fused).run()
    assert run.stopped is None, run.stopped
    return run.log


def test_the_reading_is_quantized_to_the_resolution_and_within_half_of_it() -> None:
    log = _run({"encoder.resolution": [1e-4, 2e-4, 5e-4]})
    r = np.array([1e-4, 2e-4, 5e-4])
    steps = log["q_measured"] / r
    np.testing.assert_allclose(steps, np.round(steps), rtol=0.0, atol=1e-6)
    assert np.all(np.abs(log["q_measured"] - log["q"]) <= r / 2 * (1 + 1e-9))
    np.testing.assert_array_equal(log["dq_measured"], log["dq"])  # velocity = "plant"


def test_the_noise_has_its_standard_deviation_and_its_seed() -> None:
    logs = [_run({"encoder.noise_std": 1e-3, "encoder.seed": seed}) for seed in (5, 5, 6)]
    error = logs[0]["q_measured"] - logs[0]["q"]
    assert np.std(error) == pytest.approx(1e-3, rel=0.05) and abs(np.mean(error)) < 1e-4
    np.testing.assert_array_equal(logs[0]["q_measured"], logs[1]["q_measured"])
    assert not np.allclose(logs[0]["q_measured"], logs[2]["q_measured"])


def test_the_rate_is_the_filtered_difference_of_the_reading() -> None:
    cutoff = 40.0
    log = _run({"encoder.resolution": 1e-4, "encoder.velocity": "difference", "encoder.velocity_cutoff": cutoff})
    q_m, alpha = log["q_measured"], 1.0 - np.exp(-2.0 * np.pi * cutoff * DT_S)
    want = np.empty_like(q_m)
    want[0] = log["dq"][0]
    for k in range(1, len(q_m)):
        want[k] = want[k - 1] + alpha * ((q_m[k] - q_m[k - 1]) / DT_S - want[k - 1])
    np.testing.assert_allclose(log["dq_measured"], want, rtol=0.0, atol=1e-9)
    late = slice(200, None)  # past the filter's start: it follows the plant's rate to its lag and the quantization
    miss = np.sqrt(np.mean((log["dq_measured"][late] - log["dq"][late]) ** 2))
    assert miss < 0.1 * np.sqrt(np.mean(log["dq"][late] ** 2))


@pytest.mark.parametrize(("name", "controller"), [("paper-tuned", None), ("paper-tuned", "nominal"),
                                                  ("ur5-wall", None), ("ur5-wall", "exact")])
def test_the_compiled_reading_is_the_reference_paths(name: str, controller: str | None) -> None:
    sensors = {"encoder.noise_std": 2e-5, "encoder.resolution": 1e-4, "encoder.velocity": "difference"}
    fast, slow = (_run(sensors, name=name, controller=controller, fused=fused, duration_s=0.3)
                  for fused in (True, False))
    for key in ("x", "q_measured", "dq_measured", "tau", "err_Dx", "err_Gx"):  # the log's true matrices: the plant's
        np.testing.assert_allclose(fast[key], slow[key], rtol=0.0, atol=1e-9 * max(np.abs(slow[key]).max(), 1.0),
                                   err_msg=key)


def test_the_controller_acts_on_the_reading() -> None:
    """A coarse encoder (20 mrad) costs tracking: the controller's x is off by the reading's error."""
    fine, coarse = _run({}), _run({"encoder.resolution": 2e-2})
    np.testing.assert_array_equal(fine["q_measured"], fine["q"])
    error = {key: np.sqrt(np.mean(np.sum((log["x"] - log["x_d"]) ** 2, axis=1))) for key, log in
             (("fine", fine), ("coarse", coarse))}
    assert error["coarse"] > 2 * error["fine"], error
    assert np.abs(coarse["tau"] - fine["tau"]).max() > 10.0  # [N m]


@pytest.mark.parametrize("fused", [True, False])
def test_exact_the_oracle_reads_the_plants_state_and_nominal_the_sensors(fused: bool) -> None:
    coarse = {"encoder.resolution": 2e-2}
    plain, oracle = _run({}, controller="exact", fused=fused), _run(coarse, controller="exact", fused=fused)
    np.testing.assert_array_equal(oracle["q_measured"], oracle["q"])
    np.testing.assert_array_equal(oracle["x"], plain["x"])
    nominal = _run(coarse, controller="nominal", fused=fused)
    assert np.abs(nominal["q_measured"] - nominal["q"]).max() > 1e-3
