"""fly_summary.json is valid JSON whatever the numbers (NaN/inf → null), and the saved-params
file's reconciliation rules (gcs_plugin.preflight.param_store), on a parameter table in memory."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from gcs_plugin.preflight.param_store import prepare_tuning, read_saved, saved_params_path
from gcs_plugin.swarm.fly_summary import json_safe, write_json_atomic
from tests.gcs_plugin.sim_helpers import async_test


def test_summary_with_nan_and_inf_is_written_as_null(tmp_path):
    path = tmp_path / "fly_summary.json"
    write_json_atomic(path, {"a": math.nan, "b": [np.float64("inf"), 1.5, np.int64(3)],
                             "c": {"d": -math.inf, "e": np.array([np.nan, 2.0])}})
    doc = json.loads(path.read_text())
    assert doc == {"a": None, "b": [None, 1.5, 3], "c": {"d": None, "e": [None, 2.0]}}
    assert not (tmp_path / "fly_summary.json.tmp").exists()
    assert json_safe((math.nan,)) == [None]


class _ParamTable:
    """The vehicle side of PARAM_* for prepare_tuning: get/set by name (a dict)."""

    def __init__(self, values: dict[str, float]) -> None:
        self.values = dict(values)
        self.system_id, self.name = 3, "px4:3"

    async def get_param(self, name: str, timeout_s: float = 10.0) -> float:
        return self.values[name]

    async def set_param(self, name: str, value: float, timeout_s: float = 10.0) -> None:
        self.values[name] = value


@async_test
async def test_a_leftover_file_restores_only_what_still_carries_our_tuning(tmp_path):
    vehicle = _ParamTable({"MPC_XY_P": 1.8, "MPC_ACC_HOR": 3.5, "NAV_MC_ALT_RAD": 0.2})
    # an interrupted run saved the own values and tuned MPC_XY_P 1.8, MPC_ACC_HOR 4,
    # NAV_MC_ALT_RAD 0.2; someone set MPC_ACC_HOR 3.5 by hand since
    path = saved_params_path(tmp_path, 3)
    path.write_text(json.dumps({"saved": {"MPC_XY_P": 0.95, "MPC_ACC_HOR": 3.0,
                                          "NAV_MC_ALT_RAD": 0.8},
                                "tuned": {"MPC_XY_P": 1.8, "MPC_ACC_HOR": 4.0,
                                          "NAV_MC_ALT_RAD": 0.2}}))
    prep = await prepare_tuning(vehicle, {"MPC_XY_P": 1.8, "MPC_ACC_HOR": 4.0}, tmp_path)
    assert prep.restored_from_file == {"MPC_XY_P": 0.95, "NAV_MC_ALT_RAD": 0.8}
    assert vehicle.values == {"MPC_XY_P": 0.95, "MPC_ACC_HOR": 3.5, "NAV_MC_ALT_RAD": 0.8}
    assert prep.own_values == {"MPC_XY_P": 0.95, "MPC_ACC_HOR": 3.5}  # never 1.8
    doc = read_saved(path)
    assert doc["saved"] == prep.own_values and doc["tuned"]["MPC_XY_P"] == 1.8


@async_test
async def test_first_run_saves_the_own_values_before_anything_is_set(tmp_path):
    vehicle = _ParamTable({"MPC_XY_P": 0.95})
    prep = await prepare_tuning(vehicle, {"MPC_XY_P": 1.8}, tmp_path)
    assert prep.restored_from_file == {} and vehicle.values == {"MPC_XY_P": 0.95}
    assert read_saved(prep.path)["saved"] == {"MPC_XY_P": pytest.approx(0.95)}


def test_an_unreadable_saved_file_is_an_error_not_a_guess(tmp_path):
    from gcs_plugin.errors import LinkError

    path = saved_params_path(tmp_path, 1)
    path.write_text("{not json")
    with pytest.raises(LinkError, match="read saved params"):
        read_saved(path)
