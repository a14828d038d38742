"""Each named quantity is declared once (popsim.model.tables, popsim.model.parameters,
popsim.model.valve_models) and everything else derives from it: the kernels' indices, the Parquet
units, the status columns, the valve models' capabilities."""

import os
import subprocess
import sys
import textwrap

import pytest

from popsim.model import tables
from popsim.solver import status_detail, status_name
from popsim.kernels import layout as L
from popsim.model.parameters import PARAMETER_TABLE
from popsim.io.columns import column_units, initial_state_column
from popsim.model.valve_models import VALVE_MODEL_TABLE, ValveModel, valve_model, valve_model_code
from popsim.errors import InputError


@pytest.mark.parametrize("prefix, rows", [
    ("", PARAMETER_TABLE), ("", tables.STATES), ("AUX_", tables.RHS_OUTPUTS),
    ("S_", tables.SUMMARIES), ("C_", tables.COUNTERS), ("STATUS_", tables.STATUSES),
    ("", VALVE_MODEL_TABLE),
])
def test_every_kernel_index_is_the_row_of_its_table(prefix, rows):
    for i, row in enumerate(rows):
        assert getattr(L, prefix + row.name.upper()) == i, row.name


def test_the_kernels_sizes_are_the_tables_sizes():
    assert (L.N_PARAMS, L.N_STATES, L.N_AUX, L.N_SUMMARIES, L.N_COUNTERS) == (
        len(PARAMETER_TABLE), len(tables.STATES), len(tables.RHS_OUTPUTS),
        len(tables.SUMMARIES), len(tables.COUNTERS))
    # the leaflet states come last: a model without leaflets integrates the others only
    assert tables.STATE_NAMES[L.N_CIRCULATION_STATES] == "theta_ao"
    assert all(not row.name.startswith(("theta", "omega")) for row in tables.CIRCULATION_STATES)
    # the quadratures are the leading outputs (kernels/stepper.py integrates the first ones)
    assert tables.RHS_OUTPUT_NAMES[:L.N_QUADRATURES] == (
        "q_ao", "q_mi", "q_po", "q_ti", "forward_dp_ao", "forward_q_ao", "forward_v2_ao")


def test_every_quantity_has_a_unit_and_a_meaning():
    for rows in (tables.STATES, tables.RHS_OUTPUTS, tables.SUMMARIES, tables.COUNTERS):
        for row in rows:
            assert row.unit and row.meaning, row.name


def test_parquet_units_come_from_the_tables():
    units = column_units()
    for row in tables.STATES:
        assert units[initial_state_column(row.name, row.unit)] == row.unit
    for row in tables.SUMMARIES:
        assert units[row.name] == row.unit
    for row in PARAMETER_TABLE:
        assert units[row.name] == row.unit


def test_status_columns_come_from_the_status_table():
    assert [status_name(i) for i in range(len(tables.STATUSES))] == [
        "ok", "not_converged", "failed", "failed", "failed", "failed"]
    assert status_detail(L.STATUS_NEGATIVE_VOLUME).startswith("negative chamber volume")
    assert status_detail(L.STATUS_OK) == ""


def test_the_valve_models_capabilities():
    m1, m2, m3 = (valve_model(name) for name in ("M1", "M2", "M3"))
    assert not m1.has_leaflets and m1.opening == "ar_max" and m1.flow_law == "orifice"
    assert m2.has_leaflets and m2.leaflet_gain == "force_coefficient" and m2.flow_law == "orifice"
    assert m3.has_leaflets and m3.leaflet_gain == "geometry" and m3.flow_law == "nozzle"
    assert L.HAS_LEAFLETS == (False, True, True) and L.NOZZLE_LAW == (False, False, True)
    assert valve_model_code("m3") == L.M3
    with pytest.raises(InputError, match="one of M1, M2, M3"):
        valve_model_code("M7")


@pytest.mark.parametrize("fields, message", [
    (dict(has_leaflets=False, flow_law="orifice", leaflet_gain="geometry", opening="ar_max"),
     "leaflet gain"),
    (dict(has_leaflets=True, flow_law="orifice", leaflet_gain="geometry", opening="ar_max"),
     "theta_max"),
    (dict(has_leaflets=True, flow_law="poiseuille", leaflet_gain="geometry",
          opening="theta_max"), "flow_law"),
])
def test_an_inconsistent_valve_model_is_refused(fields, message):
    with pytest.raises(ValueError, match=message):
        ValveModel("MX", "inconsistent", "test", **fields)


TOY_MODEL = textwrap.dedent("""
    import math
    import popsim.model.valve_models as vm
    # a fourth model in one row: M2's leaflet dynamics (force coefficient Kp) with M3's nozzle law
    vm.VALVE_MODEL_TABLE += (vm.ValveModel(
        "M4", "Kp leaflets, nozzle flow", "test", has_leaflets=True, flow_law="nozzle",
        leaflet_gain="force_coefficient", opening="theta_max"),)
    from popsim import simulate
    from popsim.kernels import layout
    assert layout.M4 == 3 and layout.NOZZLE_LAW[3] and not layout.GEOMETRIC_LEAFLET_GAIN[3]
    runs = {name: simulate(name, case=3, beats=6) for name in ("M2", "M3", "M4")}
    for name, run in runs.items():
        assert run.status == "ok", (name, run.status)
    s = {name: run.summary for name, run in runs.items()}
    assert math.isfinite(s["M4"]["ao_peak_reynolds"])          # the nozzle law ran
    assert math.isnan(s["M2"]["ao_peak_reynolds"])
    assert 20 < s["M4"]["stroke_volume_ml"] < 150
    assert s["M4"]["ao_mean_gradient_mmhg"] != s["M3"]["ao_mean_gradient_mmhg"]  # Kp, not I_o
    assert s["M4"]["ao_mean_gradient_mmhg"] != s["M2"]["ao_mean_gradient_mmhg"]  # nozzle law
    print("toy model ran")
""")


@pytest.mark.slow
def test_a_fourth_valve_model_is_one_table_row(tmp_path):
    # in its own process: the kernels fold the capabilities in when they compile, and the
    # cache directory is keyed by them (kernels/__init__.py), so M4 compiles afresh
    run = subprocess.run([sys.executable, "-c", TOY_MODEL], capture_output=True, text=True,
                         timeout=900, cwd=tmp_path,
                         env=dict(os.environ, NUMBA_CACHE_DIR=str(tmp_path / "cache")))
    assert run.returncode == 0, run.stdout + run.stderr
    assert "toy model ran" in run.stdout


def test_a_valve_code_outside_the_table_is_refused_before_the_kernels():
    import numpy as np

    from popsim.solver import SolverSettings, run_cohort
    from popsim.model.parameters import default_vector
    for code in (len(VALVE_MODEL_TABLE), -1, 1.0):
        with pytest.raises(ValueError, match="valve_code"):
            run_cohort(default_vector()[:, None], code, SolverSettings(), 2, 2, 0.0)
    assert np.isfinite(run_cohort(default_vector()[:, None], L.M1, SolverSettings(), 2, 2,
                                  0.0)["summaries"][0, L.S_STROKE_VOLUME_ML])


def test_the_light_defaults_name_the_kernels_methods():
    """The command line takes its choices from popsim.model.defaults (no numba): the method
    names there are the method table's (kernels/tableaus.py), in its order."""
    from popsim.kernels.tableaus import METHODS
    from popsim.model import defaults
    assert defaults.METHOD_NAMES == tuple(METHODS)
