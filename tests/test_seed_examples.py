"""The seed's examples 4.2-4.7, 5.2-5.5, 6.1-6.4 and 10.2-10.5 from the shipped studies.

Each test loads a study file (``studies/ex*.toml``), runs it, and asserts the seed's
numbers where they reproduce (its tables, typed into the tests from the seed), or the
trend the seed states where its earthquake record is unknown and El Centro stands in
(those numbers are not comparable one to one; see studies/README.md).  Rows that do not
reproduce are recorded in studies/README.md, not asserted here.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from reatool.control.base import DesignContext
from reatool.dynamics import linearize
from reatool.model.table import read_toml
from reatool.study import load_study, run_study, study_from_dict

ROOT = Path(__file__).resolve().parents[1]
STUDIES = ROOT / "studies"
KIP, INCH, CM, KN = 4448.2216152605, 0.0254, 0.01, 1000.0
KNM, KW = 1000.0, 1000.0


def runs_of(study, names=None) -> dict:
    return {r.name: r.metrics for r in run_study(study, controllers=names)}


def ratio(runs, name, metric, base="passive") -> float:
    return runs[name].value(metric) / runs[base].value(metric)


# --- SDOF, wind --------------------------------------------------------------------------

def test_ex4_7_discrete_time_reproduces_tables_4_1_and_4_6():
    # dt = sample time = 0.1 s: the seed's P and FF rows to their printed digits
    s = load_study(STUDIES / "ex4_7_discrete.toml")
    assert s.options.dt == pytest.approx(0.1) and s.options.Ts == pytest.approx(0.1)
    r = runs_of(s, ["P", "FF"])
    seed = {"P": (0.9765, 0.3342, 26.0389, 11.5849), "FF": (1.8679, 0.9773, 18.4036, 10.0204)}
    for name, (yp, yr, zp, zr) in seed.items():
        m = r[name]
        assert m.value("floor1.disp.peak") / INCH == pytest.approx(yp, rel=2e-4)
        assert m.value("floor1.disp.rms") / INCH == pytest.approx(yr, rel=3e-4)
        assert m.value("tmd.stroke.peak") / INCH == pytest.approx(zp, rel=2e-4)
        assert m.value("tmd.stroke.rms") / INCH == pytest.approx(zr, rel=2e-4)
    # so does Table 5.1's LQ row (quickstart.toml) on the same 0.1 s grid
    d = read_toml(STUDIES / "quickstart.toml")
    d.update(dt=0.1, reference={}, controller=[c for c in d["controller"] if c["name"] == "LQ"])
    m = runs_of(study_from_dict(d, STUDIES / "quickstart.toml"))["LQ"]
    for metric, seed_value in (("floor1.disp.peak", 0.9148), ("floor1.disp.rms", 0.4801),
                               ("tmd.stroke.peak", 20.8562), ("tmd.stroke.rms", 10.0273)):
        assert m.value(metric) / INCH == pytest.approx(seed_value, rel=2e-4), metric


def test_ex6_1_sliding_surfaces_are_the_seeds():
    # Table 6.1 does not reproduce (studies/README.md); the surfaces the study designs do
    s = load_study(STUDIES / "ex6_1_sliding_wind.toml")
    pl = s.plant
    ctx = DesignContext(plant=pl, linear=linearize(pl), sample_time=s.options.Ts,
                        dt=s.options.dt)
    seed = {"SM_PP": [8.4465, 3.0023, 252.6342, 5.4442],
            "SM_QM": [-16.4580, 0.4905, 13.2634, 0.7506]}
    for name, S_seed in seed.items():
        c = s.controller(name)
        c.design(ctx)
        S_file = np.ravel(c.S) * pl.measured_state_scale   # per file unit of each state
        S_file = S_file / S_file[2] * S_seed[2]
        assert np.allclose(S_file, S_seed, rtol=2e-4, atol=2e-4), name


# --- SDOF, earthquake (El Centro for the seed's unknown record: trends) -------------------

def test_ex4_2_and_4_6_proportional_and_feedforward_are_ineffective_under_the_quake():
    # seed: P (K = 15) "is ineffective for the given earthquake"; FF "very much similar to
    # the uncontrolled case"
    s = load_study(STUDIES / "ex4_2_quake.toml")
    rec = s.excitations[0]
    assert rec.peak / INCH == pytest.approx(17.53, rel=1e-9)
    r = runs_of(s)
    assert 0.9 < ratio(r, "P", "floor1.disp.peak") < 1.0
    f = load_study(STUDIES / "ex4_6_feedforward_quake.toml")
    rf = runs_of(f)
    assert ratio(rf, "FF", "floor1.disp.peak") == pytest.approx(1.0, abs=0.02)


def test_ex5_2_lq_reduces_the_quake_peak_at_the_cost_of_stroke():
    # seed Table 5.2: peak displacement down (-39 %), stroke up (+421 %)
    r = runs_of(load_study(STUDIES / "ex5_2_quake.toml"))
    assert ratio(r, "LQ", "floor1.disp.peak") < 1.0
    assert ratio(r, "LQ", "floor1.disp.rms") < 1.0
    assert ratio(r, "LQ", "tmd.stroke.peak") > 2.0


def test_ex6_2_quake_is_scaled_to_the_seeds_peak():
    # Table 6.2 does not reproduce with El Centro (studies/README.md)
    s = load_study(STUDIES / "ex6_2_sliding_quake.toml")
    assert s.excitations[0].peak / INCH == pytest.approx(17.53, rel=1e-9)
    assert {c.name for c in s.controllers} == {"passive", "SM_PP", "SM_QM"}


def test_ex10_3_lq_and_sliding_reduce_the_quake_peak():
    # seed Table 10.2: both reduce the peak displacement, and lengthen the stroke
    r = runs_of(load_study(STUDIES / "ex10_3_rea_quake.toml"))
    for name in ("LQ", "SM"):
        assert ratio(r, name, "floor1.disp.peak") < 1.0, name
        assert ratio(r, name, "tmd.stroke.peak") > 5.0, name


# --- SDOF + REA, generation mode ---------------------------------------------------------

@pytest.mark.parametrize("study,command,peak", [
    ("ex10_2_generation_wind.toml", 5.65, None), ("ex10_4_generation_quake.toml", 1000.0, 8.76)])
def test_ex10_2_and_10_4_generation_commands_lock_the_damper(study, command, peak):
    # seed Ex. 10.2 / 10.4: torque commands 5.65 and 1000 kN*m (the model's torque unit is
    # kip*in). Through the 3.3 mm screw either is thousands of kip on the damper: the
    # 2-quadrant drive brakes it to a stop (the torque it needs stays below the command),
    # it never motors, and the damper barely strokes compared with the passive run.
    s = load_study(STUDIES / study)
    if peak is not None:
        assert s.excitations[0].peak / INCH == pytest.approx(peak, rel=1e-9)
    passive, gen = run_study(s, controllers=["passive", "GEN"])
    assert gen.metrics.value("tmd.torque.peak") / KNM <= command * (1 + 1e-9)
    work = gen.result.work[:, 2]  # cumulative actuator work on the structure
    assert np.all(np.diff(work) <= 1e-9 * max(1.0, np.abs(work).max()))
    assert (gen.metrics.value("tmd.stroke.peak")
            < 0.05 * passive.metrics.value("tmd.stroke.peak"))


# --- 8-story fixed base, wind ------------------------------------------------------------

def _assert_fixed8_table(m, Z, R, Y, stroke, rel_peak, rel_rms):
    for i in range(8):
        assert m.value(f"floor{i + 1}.drift.peak") / CM == pytest.approx(Z[i], rel=rel_peak)
        assert m.value(f"floor{i + 1}.drift.rms") / CM == pytest.approx(R[i], rel=rel_rms)
        assert m.value(f"floor{i + 1}.disp.peak") / CM == pytest.approx(Y[i], rel=rel_peak)
    assert m.value("tmd.stroke.peak") / CM == pytest.approx(stroke[0], rel=rel_peak)
    assert m.value("tmd.stroke.rms") / CM == pytest.approx(stroke[1], rel=rel_rms)


def test_ex4_3_proportional_column_of_table_4_3_with_a_fast_controller():
    # Table 4.3's P column (K = 10000 kN/m on the top floor's displacement) reproduces
    # with near-continuous control (2 ms), not with the 0.1 s hold of ex4_3_fixed8_wind.
    d = read_toml(STUDIES / "ex4_3_fixed8_wind.toml")
    d.update(dt=0.002, sample_time=0.002, reference={})
    d["controller"] = [{"name": "P", "kind": "proportional", "output": "floor8.disp",
                        "gain": 10000}]
    m = runs_of(study_from_dict(d, STUDIES / "ex4_3_fixed8_wind.toml"))["P"]
    _assert_fixed8_table(
        m, Z=[1.3400, 1.3520, 1.4422, 1.3603, 1.2591, 1.1207, 0.9006, 1.0235],
        R=[0.4867, 0.4926, 0.5295, 0.5082, 0.4892, 0.4796, 0.4860, 0.5537],
        Y=[1.3400, 2.6920, 4.1342, 5.4945, 6.7536, 7.8730, 8.7249, 9.0484],
        stroke=(225.2129, 121.1703), rel_peak=7e-3, rel_rms=7e-3)
    assert m.value("tmd.force.peak") / KN == pytest.approx(905, rel=3e-3)  # seed text


def test_ex5_4_lq_reproduces_table_5_3():
    s = load_study(STUDIES / "ex5_4_fixed8_lqr.toml")
    m = runs_of(s, ["LQ"])["LQ"]
    _assert_fixed8_table(
        m, Z=[1.3374, 1.3574, 1.4674, 1.4179, 1.3703, 1.3226, 1.2232, 1.0252],
        R=[0.5942, 0.6032, 0.6522, 0.6307, 0.6100, 0.5893, 0.5432, 0.4438],
        Y=[1.3374, 2.6946, 4.1618, 5.5797, 6.9473, 8.2564, 9.4428, 10.3155],
        stroke=(94.8030, 40.4955), rel_peak=1.5e-3, rel_rms=2.5e-3)
    assert s.reference["LQ"]["floor3.drift.peak"] / CM == pytest.approx(1.4674)


def test_ex6_3_sliding_reproduces_table_6_3():
    s = load_study(STUDIES / "ex6_3_fixed8_sliding.toml")
    m = runs_of(s, ["SM"])["SM"]
    _assert_fixed8_table(
        m, Z=[1.7172, 1.7439, 1.8865, 1.8245, 1.7618, 1.6902, 1.5164, 1.0810],
        R=[0.7849, 0.7973, 0.8630, 0.8353, 0.8076, 0.7766, 0.7003, 0.5072],
        Y=[1.7172, 3.4611, 5.3476, 7.1721, 8.9339, 10.6241, 12.1405, 13.2206],
        stroke=(2.9734, 1.4094), rel_peak=1.5e-2, rel_rms=5e-3)


def test_ex10_5_fixed_base_rea_reproduces_table_10_3_p_and_lq():
    s = load_study(STUDIES / "ex10_5_fixed8_rea.toml")
    r = runs_of(s, ["P", "LQ", "SM"])
    lq, p, sm = r["LQ"], r["P"], r["SM"]
    # LQ (our reading Q = 5 I on the drifts): drift 1.4738 cm, torque 4.4434 kN*m,
    # power 954.9 kW, stroke 69.84 cm
    assert lq.value("floor3.drift.peak") / CM == pytest.approx(1.4738, rel=1e-3)
    assert lq.value("tmd.torque.peak") / KNM == pytest.approx(4.4434, rel=1.5e-2)
    assert lq.value("tmd.power.peak") / KW == pytest.approx(954.8924, rel=2.5e-2)
    assert lq.value("tmd.stroke.peak") / CM == pytest.approx(69.8386, rel=3.5e-2)
    # P (K = 40 on the top floor): drift 1.7066, stroke 88.10, torque 4.3355, 1394.5 kW
    assert p.value("floor3.drift.peak") / CM == pytest.approx(1.7066, rel=3.5e-2)
    assert p.value("tmd.stroke.peak") / CM == pytest.approx(88.1034, rel=2e-2)
    assert p.value("tmd.torque.peak") / KNM == pytest.approx(4.3355, rel=4e-2)
    assert p.value("tmd.power.peak") / KW == pytest.approx(1394.5, rel=5.5e-2)
    # SM: the drift only (its torque and power are not the seed's)
    assert sm.value("floor3.drift.peak") / CM == pytest.approx(1.8850, rel=1.5e-2)


# --- 8-story base isolated, earthquake (El Centro: trends) -------------------------------

def test_base8_quake_peak_is_the_seeds_ground_force_over_the_total_mass():
    # seed Ex. 4.4: peak ground force on the structure 7541 kN
    s = load_study(STUDIES / "ex4_4_base8_quake.toml")
    mass = (450.0 + 8 * 345.6 + 172.8) * 1000.0  # kg (seed Table 4.4)
    assert s.excitations[0].peak * mass / KN == pytest.approx(7541, rel=5e-4)
    for other in ("ex5_5_base8_lqr_quake.toml", "ex6_4_base8_sliding_quake.toml",
                  "ex10_5_base8_rea_quake.toml"):
        assert load_study(STUDIES / other).excitations[0].peak == pytest.approx(
            s.excitations[0].peak)


def test_ex4_4_proportional_reduces_base_and_first_story_slightly():
    # seed Table 4.5: base -7 %, first-story drift -4 %, stroke +88 %
    r = runs_of(load_study(STUDIES / "ex4_4_base8_quake.toml"))
    assert 0.85 < ratio(r, "P", "base.drift.peak") < 0.97
    assert 0.9 < ratio(r, "P", "floor1.drift.peak") < 1.0
    assert ratio(r, "P", "tmd.stroke.peak") > 1.2


def test_ex5_5_lq_reductions_match_table_5_4():
    # seed Table 5.4: base 12.5719 -> 11.6045 cm (-7.7 %), first story 0.5401 -> 0.5314
    # (-1.6 %); these relative reductions hold under El Centro too
    r = runs_of(load_study(STUDIES / "ex5_5_base8_lqr_quake.toml"))
    assert ratio(r, "LQ", "base.drift.peak") == pytest.approx(11.6045 / 12.5719, abs=0.01)
    assert ratio(r, "LQ", "floor1.drift.peak") == pytest.approx(0.5314 / 0.5401, abs=0.01)


def test_ex10_5_base_isolated_rea_lq_reduces_the_drift_most():
    # seed Table 10.4: "Linear quadratic control gives the largest reduction"
    r = runs_of(load_study(STUDIES / "ex10_5_base8_rea_quake.toml"))
    d = {n: r[n].value("floor1.drift.peak") for n in ("passive", "P", "LQ", "SM")}
    assert d["LQ"] < min(d["P"], d["SM"], d["passive"])
    assert r["LQ"].value("base.drift.peak") < r["passive"].value("base.drift.peak")


# --- sensitivity figures as sweeps -------------------------------------------------------

SWEEPS = sorted(p.name for p in STUDIES.glob("ex*_sweep.toml"))


@pytest.mark.parametrize("name", SWEEPS)
def test_seed_sweep_studies_resolve(name):
    from reatool.sweep import prepare_sweep

    setup = prepare_sweep(STUDIES / name)   # the paths resolve against the study
    study = load_study(STUDIES / name)
    d = study.options.duration
    assert setup.points
    for point in setup.points:            # a sample time must divide the duration
        ts = point.get("sample_time")
        if ts is not None:
            assert abs(d / ts - round(d / ts)) < 1e-9, (name, ts)


def test_ex5_3_q11_sweep_trades_displacement_for_stroke():
    # seed Ex. 5.3: a larger Q11 lowers the displacement at the cost of the stroke
    # (run on a 20 s copy)
    from reatool.sweep import run_sweep

    d = read_toml(STUDIES / "ex5_3_q11_sweep.toml")
    d["duration"] = 20.0
    df = run_sweep(study_from_dict(d, STUDIES / "ex5_3_q11_sweep.toml"))
    assert set(df["status"]) == {"ok"}
    col = "controller.LQ.Q.floor1.z"
    disp = df[df.metric == "floor1.disp.peak"].sort_values(col)["value"].to_numpy()
    stroke = df[df.metric == "tmd.stroke.peak"].sort_values(col)["value"].to_numpy()
    assert len(disp) == 9
    assert np.all(np.diff(disp) < 0) and np.all(np.diff(stroke) > 0)
