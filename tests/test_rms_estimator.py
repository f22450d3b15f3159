"""Stationary RMS of loops whose controller runs on an estimate (``reatool rms`` of LQG,
H2 and observer loops with ``[[sensor]]`` readings).

Independent references, all computed here:

- an SDOF + TMD under white ground acceleration with an LQG on an accelerometer and the
  stroke: the plant written out by hand (masses, springs, dashpots), sampled with
  scipy's matrix exponential, the LQR gain from ``scipy.linalg.solve_discrete_are``, the
  Kalman gain from python-control's ``dlqe``, the closed loop of plant, estimator and
  held command assembled by hand and its covariance from
  ``scipy.linalg.solve_discrete_lyapunov``;
- a long time-domain run of the same loop with its seeded sensor noise: the ergodic mean
  square within 4 standard errors (batch means of the run itself);
- every state measured with vanishing noise: the LQG's RMS tends to the full-state LQR's.
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
import scipy.linalg as sla

import reatool as rt
from reatool.analysis.covariance import stationary_response
from reatool.cli import main

control = pytest.importorskip("control")

S0 = 0.002                                   # m^2/s^3, two-sided per rad/s
M1, C1, K1 = 1000.0, 502.6548, 157913.67     # the structure: 2 Hz, 2 %
MD, CD, KD = 50.0, 60.0, 7200.0              # the TMD
NA, NS = 0.05, 1e-3                          # accelerometer [m/s^2], stroke [m] noise
QW = 0.5                                     # the Kalman filter's ground noise [m/s^2]
Q_LQR = {"floor1.z": 1e6, "tmd.z": 0.0, "floor1.v": 1e3, "tmd.v": 0.0}
R_LQR = 1e-6

MODEL = f"""name = "SDOF + TMD"
units = {{ length = "m", force = "N", time = "s" }}
coordinates = "ground"
[[story]]
name = "floor1"
mass = {M1!r}
damping = {C1!r}
stiffness = {K1!r}
[[damper]]
name = "tmd"
host = "floor1"
mass = {MD!r}
damping = {CD!r}
stiffness = {KD!r}
"""


def _q_table(q):
    return "{ " + ", ".join(f'"{k}" = {v!r}' for k, v in q.items()) + " }"


def _study(tmp_path, *, dt=0.01, ts=0.01, duration=10.0, sensors=None, controllers=None,
           seed=3, extra=""):
    (tmp_path / "m.toml").write_text(MODEL)
    if sensors is None:
        sensors = [("a1", "floor1.acc", NA), ("s1", "tmd.stroke", NS)]
    text = (f'model = "{tmp_path / "m.toml"}"\nnonlinear = false\nduration = {duration!r}\n'
            f'dt = {dt!r}\nsample_time = {ts!r}\n{extra}\n[[excitation]]\nkind = "white-noise"\n'
            f'S0 = {S0!r}\nrecord_dt = {dt!r}\nseed = {seed}\n')
    for i, (name, what, noise) in enumerate(sensors):
        text += (f'\n[[sensor]]\nname = "{name}"\nmeasures = "{what}"\nnoise = {noise!r}\n'
                 f'seed = {i + 11}\n')
    names = ", ".join(f'"{s[0]}"' for s in sensors)
    if controllers is None:
        controllers = (f'name = "LQG"\nkind = "lqg"\nQ = {_q_table(Q_LQR)}\nR = {R_LQR!r}\n'
                       f'discrete = true\nsensors = [{names}]\nprocess_noise = {QW!r}\n')
    for c in ([controllers] if isinstance(controllers, str) else controllers):
        text += f"\n[[controller]]\n{c}"
    f = tmp_path / "s.toml"
    f.write_text(text)
    return f


def _plant():
    """``A, B, H_g`` of the SDOF + TMD in ground coordinates ``(q1, q2, v1, v2)``; the
    force ``u`` pushes the TMD and pulls the floor."""
    Mm = np.diag([M1, MD])
    Kk = np.array([[K1 + KD, -KD], [-KD, KD]])
    Cc = np.array([[C1 + CD, -CD], [-CD, CD]])
    Mi = np.linalg.inv(Mm)
    A = np.block([[np.zeros((2, 2)), np.eye(2)], [-Mi @ Kk, -Mi @ Cc]])
    B = np.concatenate([np.zeros(2), Mi @ [-1.0, 1.0]])[:, None]
    Hg = np.array([[0.0], [0.0], [-1.0], [-1.0]])
    return A, B, Hg


def _outputs(A, B):
    """Rows ``(C, D)`` of floor1.drift, floor1.acc (absolute), tmd.stroke, tmd.force."""
    C = np.array([[1.0, 0, 0, 0], A[2], [-1.0, 1.0, 0, 0], [0, 0, 0, 0]])
    D = np.array([[0.0], B[2], [0.0], [1.0]])
    return C, D, ["floor1.drift", "floor1.acc", "tmd.stroke", "tmd.force"]


def _zoh(A, B, T):
    n, m = A.shape[0], B.shape[1]
    E = sla.expm(np.block([[A, B], [np.zeros((m, n + m))]]) * T)
    return E[:n, :n], E[:n, n:]


def _van_loan(A, GWG, T):
    n = A.shape[0]
    E = sla.expm(np.block([[-A, GWG], [np.zeros((n, n)), A.T]]) * T)
    return E[n:, n:].T @ E[:n, n:]


def _hand_lqg(T, noise, sensor_rows):
    """The stationary variances (with and without the sensors' noise) of the LQG loop
    built here, sampled at ``T`` with outputs at the sample instants."""
    A, B, Hg = _plant()
    Ad, Bd = _zoh(A, B, T)
    _, Gd = _zoh(A, Hg, T)
    Qd = _van_loan(A, Hg @ Hg.T * 2 * math.pi * S0, T)     # the true ground noise
    Qx = np.diag([Q_LQR[k] for k in ("floor1.z", "tmd.z", "floor1.v", "tmd.v")])
    P = sla.solve_discrete_are(Ad, Bd, Qx, np.array([[R_LQR]]))
    K = np.linalg.solve(R_LQR + Bd.T @ P @ Bd, Bd.T @ P @ Ad)
    Cs, Ds = sensor_rows(A, B)
    Rv = np.diag(np.square(noise))
    _, Pk, _ = control.dlqe(Ad, Gd, Cs, np.array([[QW**2]]), Rv)  # the a-priori covariance
    Mk = Pk @ Cs.T @ np.linalg.inv(Cs @ Pk @ Cs.T + Rv)             # current form
    n = 4
    Ux, Uh, Uv = -K @ Mk @ Cs, -K @ (np.eye(n) - Mk @ Cs), -K @ Mk
    # (x, x_hat, u_prev): x_hat the a-priori estimate; u_prev only read by the
    # reading's direct term, which the estimator subtracts again
    Acl = np.block([[Ad + Bd @ Ux, Bd @ Uh, np.zeros((n, 1))],
                    [Ad @ Mk @ Cs + Bd @ Ux, Ad @ (np.eye(n) - Mk @ Cs) + Bd @ Uh,
                     np.zeros((n, 1))],
                    [Ux, Uh, np.zeros((1, 1))]])
    Bw = np.vstack([np.eye(n), np.zeros((n + 1, n))])
    Bv = np.vstack([Bd @ Uv, Ad @ Mk + Bd @ Uv, Uv])
    assert np.abs(np.linalg.eigvals(Acl)).max() < 1
    Pq = sla.solve_discrete_lyapunov(Acl, Bw @ Qd @ Bw.T, method="bilinear")
    Pn = sla.solve_discrete_lyapunov(Acl, Bv @ Rv @ Bv.T, method="bilinear")
    Cy, Dy, names = _outputs(A, B)
    L = np.hstack([Cy + Dy @ Ux, Dy @ Uh, np.zeros((Cy.shape[0], 1))])
    Lv = Dy @ Uv
    quiet = np.diag(L @ Pq @ L.T)
    total = quiet + np.diag(L @ Pn @ L.T + Lv @ Rv @ Lv.T)
    return dict(zip(names, np.sqrt(total), strict=True)), dict(
        zip(names, np.sqrt(quiet), strict=True))


def _acc_stroke(A, B):
    return np.vstack([A[2], [-1.0, 1.0, 0, 0]]), np.vstack([B[2], [0.0]])


def test_lqg_rms_equals_the_loop_built_by_hand(tmp_path):
    st = rt.load_study(_study(tmp_path))
    r = stationary_response(st.plant, st.controllers[0], st.options, st.excitations)
    total, quiet = _hand_lqg(0.01, [NA, NS], _acc_stroke)
    for name in total:
        assert r.rms[name] == pytest.approx(total[name], rel=1e-8), name
        assert r.rms_without_noise[name] == pytest.approx(quiet[name], rel=1e-8), name
    # the noise costs something, visibly
    assert r.rms["floor1.drift"] > 1.001 * r.rms_without_noise["floor1.drift"]
    assert "readings of a1, s1" in r.method
    assert r.as_json()["rms_without_noise"]["floor1.acc"] == pytest.approx(
        quiet["floor1.acc"], rel=1e-8)


ALL_STATES = [("d1", "floor1.disp", 1.0), ("v1", "floor1.vel", 1.0),
              ("s1", "tmd.stroke", 1.0), ("w1", "tmd.stroke_velocity", 1.0)]
LQR = (f'name = "LQR"\nkind = "lqr"\nQ = {_q_table(Q_LQR)}\nR = {R_LQR!r}\n'
       'discrete = true\n')


def test_vanishing_noise_on_every_state_tends_to_the_lqr(tmp_path):
    """Every state measured (displacement, velocity, stroke, stroke velocity), the
    noise shrinking: the LQG's stationary RMS tends to the full-state LQR's, the gap
    shrinking with the noise.  The Kalman filter has process noise on every state (with
    the held ground noise alone its model's noise spans one direction, and the part of
    the true continuous noise outside it stays in the estimate whatever the sensors'
    noise: a 0.6 % gap)."""
    gaps = []
    for k, eps in enumerate((1e-5, 1e-7)):
        sensors = [(n, m, eps) for n, m, _ in ALL_STATES]
        names = ", ".join(f'"{s[0]}"' for s in sensors)
        lqg = (f'name = "LQG"\nkind = "lqg"\nQ = {_q_table(Q_LQR)}\nR = {R_LQR!r}\n'
               f'discrete = true\nsensors = [{names}]\nprocess_noise = {QW!r}\n'
               'state_noise = 1e-3\n')
        d = tmp_path / str(k)
        d.mkdir()
        st = rt.load_study(_study(d, sensors=sensors, controllers=[lqg, LQR]))
        got = [stationary_response(st.plant, c, st.options, st.excitations)
               for c in st.controllers]
        assert got[1].rms_without_noise is None  # the full-state loop has no sensors
        gaps.append(max(abs(got[0].rms[o] / got[1].rms[o] - 1)
                        for o in ("floor1.drift", "floor1.acc", "tmd.stroke", "tmd.force")))
    # the noise's variance: the gap falls with its square (2.3e-4, 2.3e-8)
    assert gaps[0] < 1e-3 and gaps[1] < 1e-7
    assert gaps[1] < gaps[0] / 3000


def _batch_means(y, batches):
    """Mean square of ``y`` and its standard error from ``batches`` batch means."""
    ms = np.mean(np.square(y[: y.size // batches * batches]).reshape(batches, -1), axis=1)
    return float(ms.mean()), float(ms.std(ddof=1) / math.sqrt(batches))


OBSERVER = 'estimator = "observer"\nobserver_poles = [-30.0, -32.0, -34.0, -36.0]\n'


@pytest.mark.parametrize("form, estimator", [("current", ""), ("predictor", ""),
                                             ("current", OBSERVER)])
def test_a_long_run_with_the_sensor_noise_agrees_within_its_standard_error(tmp_path, form,
                                                                           estimator):
    """``reatool run`` of the LQG loop — two steps per sample, an actuator delay of one
    step, the sensors' seeded noise, 2000 s of white ground motion; the Kalman filter's
    two forms and a Luenberger observer — against the
    stationary RMS: each output's mean square within 4 standard errors of its batch
    means (the first 20 s left out).  The step is short (2.5 ms) because the record is
    white noise interpolated between its samples, which the run's high frequencies
    feel: at 10 ms the full-state LQR's floor acceleration runs 5 % low, 9 standard
    errors."""
    from reatool.study import run_study
    names = '"a1", "s1"'
    lqg = (f'name = "LQG"\nkind = "lqg"\nQ = {_q_table(Q_LQR)}\nR = {R_LQR!r}\n'
           f'discrete = true\nsensors = [{names}]\nform = "{form}"\n'
           + (estimator or f"process_noise = {QW!r}\n"))
    st = rt.load_study(_study(tmp_path, dt=0.0025, ts=0.005, duration=2000.0, controllers=lqg,
                              extra="delay = 0.0025\n", seed=5))
    r = stationary_response(st.plant, st.controllers[0], st.options, st.excitations)
    run = run_study(st, progress=False)[0].result
    skip = int(20.0 / st.options.dt)
    for out in ("floor1.drift", "floor1.acc", "tmd.stroke", "tmd.force"):
        ms, se = _batch_means(run.output(out)[skip:], 40)
        assert abs(ms - r.rms[out] ** 2) < 4 * se, (out, math.sqrt(ms), r.rms[out], se / ms)
        assert se / ms < 0.05  # a test that can fail
    # the sensors' noise matters in this loop (7 % of the floor's mean square
    # acceleration): the noise-free RMS is outside the band
    ms, se = _batch_means(run.output("floor1.acc")[skip:], 40)
    assert abs(ms - r.rms_without_noise["floor1.acc"] ** 2) > 4 * se


def test_cli_prints_the_quiet_column_and_json(tmp_path, capsys):
    path = _study(tmp_path, controllers=[LQR, (
        'name = "LQG"\nkind = "lqg"\n'
        f'Q = {_q_table(Q_LQR)}\nR = {R_LQR!r}\ndiscrete = true\nsensors = ["a1", "s1"]\n'
        f'process_noise = {QW!r}\n')])
    assert main(["rms", str(path)]) == 0
    out = capsys.readouterr().out
    head = next(ln for ln in out.splitlines() if ln.strip().startswith("output"))
    assert head.split()[2:] == ["LQR", "LQG", "LQG", "quiet"]
    total, quiet = _hand_lqg(0.01, [NA, NS], _acc_stroke)
    row = next(ln for ln in out.splitlines() if ln.strip().startswith("floor1.drift"))
    vals = [float(v) for v in row.split()[2:]]
    assert vals[1:] == pytest.approx([total["floor1.drift"], quiet["floor1.drift"]],
                                     rel=1e-4)
    assert "quiet: the same loop with its sensors' noise off" in out
    assert main(["rms", str(path), "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    lqr, lqg = doc["runs"]
    assert "rms_without_noise" not in lqr
    assert lqg["rms_without_noise"]["tmd.stroke"] == pytest.approx(quiet["tmd.stroke"],
                                                                   rel=1e-8)


@pytest.mark.parametrize("change, match", [
    ({"sensor": 'saturation = 0.5\n'}, "sensor 'a1' saturates"),
    ({"controller": 'force_limit = 10.0\n'}, "its force limit is not linear"),
    ({"measures": "ground.acc"}, "read the white-noise ground acceleration"),
    ({"sensor": 'quantization = { bits = 8, range = 0.01 }\n'}, "reaches the converter's"),
    ({"sensor": 'quantization = { bits = 4, range = 1000.0 }\n'}, "below one converter step"),
    ({"controller": 'estimator = "observer"\nobserver_poles = [5.0, 6.0, 7.0, 8.0]\n'},
     "the sampled linear loop is not stable"),
])
def test_what_is_not_linear_is_refused_in_one_line(tmp_path, capsys, change, match):
    """A saturating sensor, a limit on the law, a reading of white noise, a converter
    that clips or whose step is larger than the reading's spread, an unstable observer:
    one line, exit 2."""
    (tmp_path / "m.toml").write_text(MODEL)
    what = change.get("measures", "floor1.acc")
    text = (f'model = "{tmp_path / "m.toml"}"\nnonlinear = false\nduration = 10.0\n'
            f'dt = 0.01\nsample_time = 0.01\n\n[[excitation]]\nkind = "white-noise"\n'
            f'S0 = {S0!r}\nrecord_dt = 0.01\n\n[[sensor]]\nname = "a1"\n'
            f'measures = "{what}"\nnoise = {NA!r}\n{change.get("sensor", "")}'
            f'\n[[sensor]]\nname = "s1"\nmeasures = "tmd.stroke"\nnoise = {NS!r}\n'
            f'\n[[controller]]\nname = "LQG"\nkind = "lqg"\nQ = {_q_table(Q_LQR)}\n'
            f'R = {R_LQR!r}\ndiscrete = true\nsensors = ["a1", "s1"]\n'
            + ("" if "observer" in change.get("controller", "") else
               f'process_noise = {QW!r}\n') + change.get("controller", ""))
    path = tmp_path / "s.toml"
    path.write_text(text)
    assert main(["rms", str(path)]) == 2
    err = capsys.readouterr().err.strip()
    assert match in err and "\n" not in err and "Traceback" not in err


def test_the_gradient_of_an_estimator_loop_is_refused_not_wrong(tmp_path):
    """The differentiated RMS (rms objectives) does not model the estimator: one line,
    not the gradient of a loop without it."""
    from reatool.analysis.covariance_grad import StationaryGradient
    from reatool.errors import InputError
    from reatool.simulation.design import design
    st = rt.load_study(_study(tmp_path))
    c = st.controllers[0]
    design(st.plant, c, st.options, st.excitations, nonlinear=False)
    loop = rt.ClosedLoop(st.plant, c, st.options, nonlinear=False)
    with pytest.raises(InputError, match="reads sensors: the gradient") as err:
        StationaryGradient(loop, st.excitations, [0])
    assert "\n" not in str(err.value)


FC = 8.0        # Hz: the accelerometer's Butterworth filter
GE = 0.03       # its gain error
BIAS = 5e-3     # m: the stroke sensor's bias


def _hand_filtered_lqg(T):
    """The LQG loop with a second-order Butterworth filter on the accelerometer (its
    transfer function from scipy's ``butter`` in ``ba`` form, realised by ``tf2ss``),
    a gain error on it and a bias on the stroke, which the Kalman filter (designed on
    the nominal sensors and the filter) does not know.  Returns the RMS and the means."""
    import scipy.signal as ss
    A, B, Hg = _plant()
    Ad, Bd = _zoh(A, B, T)
    _, Gd = _zoh(A, Hg, T)
    Qd = _van_loan(A, Hg @ Hg.T * 2 * math.pi * S0, T)
    Qx = np.diag([Q_LQR[k] for k in ("floor1.z", "tmd.z", "floor1.v", "tmd.v")])
    P = sla.solve_discrete_are(Ad, Bd, Qx, np.array([[R_LQR]]))
    K = np.linalg.solve(R_LQR + Bd.T @ P @ Bd, Bd.T @ P @ Ad)
    Cs, Ds = _acc_stroke(A, B)
    b, a = ss.butter(2, FC, fs=1.0 / T)
    af, bf, cf, df = ss.tf2ss(b, a)
    nf = af.shape[0]
    # the sensors' filters: the accelerometer filtered, the stroke read as it is
    Af, Bf = af, np.hstack([bf, np.zeros((nf, 1))])
    Cf = np.vstack([cf, np.zeros((1, nf))])
    Df = np.diag([df[0, 0], 1.0])
    n = 4
    # the estimator's model: the plant and the filters, reading Ca xa + Dp u_prev
    Aa = np.block([[Ad, np.zeros((n, nf))], [Bf @ Cs, Af]])
    Ba = np.vstack([Bd, np.zeros((nf, 1))])
    Bp = np.vstack([np.zeros((n, 1)), Bf @ Ds])
    Ga = np.vstack([Gd, np.zeros((nf, 1))])
    Ca, Dp = np.hstack([Df @ Cs, Cf]), Df @ Ds
    Rv = np.diag([NA**2, NS**2])
    _, Pk, _ = control.dlqe(Aa, Ga, Ca, np.array([[QW**2]]), Rv)
    Mk = Pk @ Ca.T @ np.linalg.inv(Ca @ Pk @ Ca.T + Rv)
    Ka = np.hstack([K, np.zeros((1, nf))])
    # the loop on chi = (x, s, xa, u_prev, v, 1): one row block per quantity
    na = n + nf
    nc = n + nf + na + 1 + 2 + 1
    X = np.eye(nc)[:n]
    S = np.eye(nc)[n:n + nf]
    XA = np.eye(nc)[n + nf:n + nf + na]
    UP = np.eye(nc)[n + nf + na:n + nf + na + 1]
    V = np.eye(nc)[nc - 3:nc - 1]
    ONE = np.eye(nc)[nc - 1:]
    gain = np.diag([1 + GE, 1.0])
    y = Cs @ X + Ds @ UP
    r = gain @ (Cf @ S + Df @ y) + V + np.outer([0.0, BIAS], ONE)
    e = r - Ca @ XA - Dp @ UP
    xc = XA + Mk @ e
    u = -Ka @ xc
    Mfull = np.vstack([Ad @ X + Bd @ u, Af @ S + Bf @ y, Aa @ xc + Ba @ u + Bp @ UP, u])
    ne = nc - 3
    Mx, Mv, bvec = Mfull[:, :ne], Mfull[:, ne:ne + 2], Mfull[:, -1]
    assert np.abs(np.linalg.eigvals(Mx)).max() < 1
    Qe = np.zeros((ne, ne))
    Qe[:n, :n] = Qd
    Pc = sla.solve_discrete_lyapunov(Mx, Qe + Mv @ Rv @ Mv.T, method="bilinear")
    mean = np.linalg.solve(np.eye(ne) - Mx, bvec)
    Cy, Dy, names = _outputs(A, B)
    L = Cy @ X + Dy @ u
    Le, Lv, l1 = L[:, :ne], L[:, ne:ne + 2], L[:, -1]
    var = np.diag(Le @ Pc @ Le.T + Lv @ Rv @ Lv.T)
    ybar = Le @ mean + l1
    return (dict(zip(names, np.sqrt(var + ybar**2), strict=True)),
            dict(zip(names, ybar, strict=True)))


def test_a_filtered_biased_sensor_with_a_gain_error_equals_the_loop_built_by_hand(tmp_path):
    """A Butterworth filter on the accelerometer (states of the loop and of the Kalman
    filter's model), a 3 % gain error on it and a bias on the stroke sensor (neither known
    to the estimator): the RMS, with the mean the bias gives, to 1e-8."""
    (tmp_path / "m.toml").write_text(MODEL)
    text = _study(tmp_path).read_text()
    text = text.replace('measures = "floor1.acc"\n',
                        'measures = "floor1.acc"\n'
                        f'filter = {{ kind = "butterworth", order = 2, cutoff = "{FC} Hz" }}\n'
                        f'gain_error = {GE!r}\n')
    text = text.replace('measures = "tmd.stroke"\n',
                        f'measures = "tmd.stroke"\nbias = {BIAS!r}\n')
    path = tmp_path / "f.toml"
    path.write_text(text)
    st = rt.load_study(path)
    r = stationary_response(st.plant, st.controllers[0], st.options, st.excitations)
    rms, mean = _hand_filtered_lqg(0.01)
    for name in rms:
        assert r.rms[name] == pytest.approx(rms[name], rel=1e-8), name
        assert r.mean[name] == pytest.approx(mean[name], rel=1e-8, abs=1e-12 * rms[name]), name
    # the bias shows in the stroke (the force is internal: no mean drift)
    assert abs(mean["tmd.stroke"]) > 0.01 * rms["tmd.stroke"]


def test_proportional_feedback_of_a_noisy_sensor_equals_the_loop_built_by_hand(tmp_path):
    """``kind = "proportional"`` on the stroke-velocity sensor (no estimator), noise
    0.05 m/s: u = K (v2 - v1 + noise), the loop x' = Ad x + Bd u + e by hand."""
    gain, noise = -200.0, 0.05
    ctrl = (f'name = "P"\nkind = "proportional"\noutput = "tmd.stroke_velocity"\n'
            f'gain = {gain!r}\nsensors = ["w1"]\n')
    st = rt.load_study(_study(tmp_path, sensors=[("w1", "tmd.stroke_velocity", noise)],
                              controllers=ctrl))
    r = stationary_response(st.plant, st.controllers[0], st.options, st.excitations)
    A, B, Hg = _plant()
    T = 0.01
    Ad, Bd = _zoh(A, B, T)
    Qd = _van_loan(A, Hg @ Hg.T * 2 * math.pi * S0, T)
    Cv = np.array([[0.0, 0.0, -1.0, 1.0]])
    Acl = Ad + gain * Bd @ Cv
    Bv = gain * Bd
    Pq = sla.solve_discrete_lyapunov(Acl, Qd, method="bilinear")
    Pn = sla.solve_discrete_lyapunov(Acl, noise**2 * Bv @ Bv.T, method="bilinear")
    Cy, Dy, names = _outputs(A, B)
    L, Lv = Cy + gain * Dy @ Cv, gain * Dy
    quiet = np.diag(L @ Pq @ L.T)
    total = quiet + np.diag(L @ Pn @ L.T) + noise**2 * np.diag(Lv @ Lv.T)
    for i, name in enumerate(names):
        assert r.rms[name] == pytest.approx(math.sqrt(total[i]), rel=1e-8), name
        assert r.rms_without_noise[name] == pytest.approx(math.sqrt(quiet[i]), rel=1e-8)
    assert r.rms["tmd.force"] > 1.01 * r.rms_without_noise["tmd.force"]


@pytest.mark.parametrize("inner", [
    'kind = "mpc"\nhorizon = 10\nQ = { default = 1e4 }\nR = 1e-4\n'
    'estimator = "kalman"\n',
    'kind = "sliding"\nmethod = "quadratic"\nQ = { default = 1.0 }\nestimator = "kalman"\n',
])
def test_a_switching_or_constrained_law_on_an_estimate_is_refused(tmp_path, capsys, inner):
    """MPC and sliding mode on a Kalman estimate: not linear, one line, exit 2."""
    ctrl = f'name = "C"\n{inner}sensors = ["a1", "s1"]\nprocess_noise = {QW!r}\n'
    path = _study(tmp_path, controllers=ctrl)
    assert main(["rms", str(path)]) == 2
    err = capsys.readouterr().err.strip()
    assert "law on the sensors' readings is not linear" in err and "\n" not in err


def test_the_mean_wind_on_an_estimator_loop_is_the_static_sway_it_cannot_see(tmp_path):
    """A mean wind on the SDOF + TMD with the accelerometer and the stroke: at rest
    neither reads the static sway, so the Kalman filter's estimate stays at zero and the
    LQG's mean command is zero: the mean drift is the floor's force over the story's
    stiffness, F / k1, the mean stroke and force zero (the LQR, reading the true drift,
    holds a mean force and a mean stroke instead; its force is internal: the same drift)."""
    (tmp_path / "m.toml").write_text(MODEL.replace(f"stiffness = {K1!r}\n",
                                                   f"stiffness = {K1!r}\nheight = 4.0\n"))
    names = '"a1", "s1"'
    text = (f'model = "{tmp_path / "m.toml"}"\nnonlinear = false\nduration = 60.0\n'
            'dt = 0.01\nsample_time = 0.01\n\n[[excitation]]\nkind = "turbulent-wind"\n'
            'speed = "12 m/s"\nreference_height = "10 m"\nalpha = 0.25\nspectrum = "kaimal"\n'
            'intensity = 0.25\nwidth = "10 m"\nmean = true\nrecord_dt = 0.01\nseed = 1\n'
            '\n[[sensor]]\nname = "a1"\nmeasures = "floor1.acc"\nnoise = 0.001\n'
            '\n[[sensor]]\nname = "s1"\nmeasures = "tmd.stroke"\nnoise = 1e-4\n'
            f'\n[[controller]]\n{LQR}'
            f'\n[[controller]]\nname = "LQG"\nkind = "lqg"\nQ = {_q_table(Q_LQR)}\n'
            f'R = {R_LQR!r}\ndiscrete = true\nsensors = [{names}]\nprocess_noise = 100.0\n')
    path = tmp_path / "w.toml"
    path.write_text(text)
    st = rt.load_study(path)
    ex = st.excitations[0]
    w = np.asarray(st.plant.wind_loading(ex.direction, ex.position), float) @ ex.mean_forces
    force = float(w[list(st.plant.disturbance_names).index("floor1.wind")])  # N
    lqr, lqg = (stationary_response(st.plant, c, st.options, st.excitations)
                for c in st.controllers)
    assert lqg.mean["floor1.drift"] == pytest.approx(force / K1, rel=1e-9)
    assert lqr.mean["floor1.drift"] == pytest.approx(force / K1, rel=1e-9)
    assert lqg.mean["tmd.stroke"] == 0.0 and lqg.mean["tmd.force"] == 0.0
    assert abs(lqr.mean["tmd.stroke"]) > 0.1
    for r in (lqr, lqg):
        assert r.rms["floor1.drift"] > abs(r.mean["floor1.drift"])
    assert lqg.rms_without_noise["floor1.drift"] < lqg.rms["floor1.drift"]


def test_a_converter_enters_as_its_rounding_noise(tmp_path):
    """An 8-bit converter of ±5 m/s² on the accelerometer: the reading's noise is
    noise² + step²/12 (step 10/256 m/s²), in the loop as in the Kalman filter — the loop
    by hand with that variance; the method names it."""
    step = 10.0 / 256
    (tmp_path / "m.toml").write_text(MODEL)
    text = _study(tmp_path).read_text().replace(
        'measures = "floor1.acc"\n',
        'measures = "floor1.acc"\nquantization = { bits = 8, range = 5.0 }\n')
    path = tmp_path / "q.toml"
    path.write_text(text)
    st = rt.load_study(path)
    r = stationary_response(st.plant, st.controllers[0], st.options, st.excitations)
    total, quiet = _hand_lqg(0.01, [math.sqrt(NA**2 + step**2 / 12), NS], _acc_stroke)
    for name in total:
        assert r.rms[name] == pytest.approx(total[name], rel=1e-8), name
        assert r.rms_without_noise[name] == pytest.approx(quiet[name], rel=1e-8), name
    assert "step²/12 of the converters of a1" in r.method


WG, ZG = 15.6, 0.6   # rad/s, -: the Kanai-Tajimi ground


@pytest.mark.parametrize("ground", [False, True])
def test_lqg_on_its_kanai_tajimi_model_equals_the_loop_built_by_hand(tmp_path, ground):
    """Kanai-Tajimi ground motion: the Kalman filter models the ground's filter (its
    states in the estimate, driven by the sampled white noise, no process_noise) and
    the true loop is driven by it: both built here on the augmented model
    ``[A, H_g C_f; 0, A_f]`` (the filter written in its own coordinates: the ground's
    displacement-like state ``q_g`` with ``q_g'' + 2 ζ ω q_g' + ω² q_g = n`` and
    ``a_g = 2 ζ ω q_g' + ω² q_g``), python-control's ``dlqe`` with the Van Loan noise.
    With a third sensor on the ground acceleration itself (a reading of the filter's
    states)."""
    (tmp_path / "m.toml").write_text(MODEL)
    sensors = [("a1", "floor1.acc", NA), ("s1", "tmd.stroke", NS)]
    if ground:
        sensors.append(("g", "ground.acc", NA))
    text = _study(tmp_path, sensors=sensors).read_text()
    text = text.replace('kind = "white-noise"\n',
                        f'kind = "kanai-tajimi"\nfrequency = {WG!r}\ndamping = {ZG!r}\n')
    text = text.replace(f"process_noise = {QW!r}\n", "")
    path = tmp_path / "kt.toml"
    path.write_text(text)
    st = rt.load_study(path)
    r = stationary_response(st.plant, st.controllers[0], st.options, st.excitations)
    T = 0.01
    A, B, Hg = _plant()
    Af = np.array([[0.0, 1.0], [-WG**2, -2 * ZG * WG]])
    Bf = np.array([[0.0], [1.0]])
    Cf = np.array([[WG**2, 2 * ZG * WG]])
    Ac = np.block([[A, Hg @ Cf], [np.zeros((2, 4)), Af]])
    Bc = np.vstack([B, np.zeros((2, 1))])
    Bn = np.vstack([np.zeros((4, 1)), Bf])
    Ad, Bd = _zoh(Ac, Bc, T)
    Qn = _van_loan(Ac, Bn @ Bn.T * 2 * math.pi * S0, T)
    Qx = np.diag([Q_LQR[k] for k in ("floor1.z", "tmd.z", "floor1.v", "tmd.v")])
    P = sla.solve_discrete_are(Ad[:4, :4], Bd[:4], Qx, np.array([[R_LQR]]))
    K = np.linalg.solve(R_LQR + Bd[:4].T @ P @ Bd[:4], Bd[:4].T @ P @ Ad[:4, :4])
    Ka = np.hstack([K, np.zeros((1, 2))])
    Cs4, Ds = _acc_stroke(A, B)
    Cs = np.hstack([Cs4, np.zeros((2, 2))])   # neither reads the ground (ground coordinates)
    Rv = np.diag([NA**2, NS**2])
    if ground:
        Cs = np.vstack([Cs, np.hstack([np.zeros((1, 4)), Cf])])
        Rv = np.diag([NA**2, NS**2, NA**2])
    _, Pk, _ = control.dlqe(Ad, np.eye(6), Cs, Qn, Rv)
    Mk = Pk @ Cs.T @ np.linalg.inv(Cs @ Pk @ Cs.T + Rv)
    n = 6
    Ux, Uh, Uv = -Ka @ Mk @ Cs, -Ka @ (np.eye(n) - Mk @ Cs), -Ka @ Mk
    Acl = np.block([[Ad + Bd @ Ux, Bd @ Uh, np.zeros((n, 1))],
                    [Ad @ Mk @ Cs + Bd @ Ux, Ad @ (np.eye(n) - Mk @ Cs) + Bd @ Uh,
                     np.zeros((n, 1))],
                    [Ux, Uh, np.zeros((1, 1))]])
    Bw = np.vstack([np.eye(n), np.zeros((n + 1, n))])
    Bv = np.vstack([Bd @ Uv, Ad @ Mk + Bd @ Uv, Uv])
    Pq = sla.solve_discrete_lyapunov(Acl, Bw @ Qn @ Bw.T, method="bilinear")
    Pn = sla.solve_discrete_lyapunov(Acl, Bv @ Rv @ Bv.T, method="bilinear")
    Cy4, Dy, names = _outputs(A, B)
    Cy = np.hstack([Cy4, np.zeros((4, 2))])
    L = np.hstack([Cy + Dy @ Ux, Dy @ Uh, np.zeros((4, 1))])
    quiet = np.diag(L @ Pq @ L.T)
    total = quiet + np.diag(L @ Pn @ L.T + (Dy @ Uv) @ Rv @ (Dy @ Uv).T)
    for i, name in enumerate(names):
        assert r.rms[name] == pytest.approx(math.sqrt(total[i]), rel=1e-8), name
        assert r.rms_without_noise[name] == pytest.approx(math.sqrt(quiet[i]), rel=1e-8)
    assert "kanai-tajimi" in r.method


def test_the_lqg_rms_does_not_depend_on_the_model_coordinates(tmp_path):
    """The same SDOF + TMD written in interstory coordinates (the TMD's state its stroke,
    the accelerometer's absolute acceleration the relative one plus the ground's): the
    same LQG (its weight on the floor's drift only), the same RMS to 1e-10."""
    got = {}
    for coords in ("ground", "interstory"):
        d = tmp_path / coords
        d.mkdir()
        q = {"floor1.z": 1e6, "default": 0.0}
        lqg = (f'name = "LQG"\nkind = "lqg"\nQ = {_q_table(q)}\nR = {R_LQR!r}\n'
               f'discrete = true\nsensors = ["a1", "s1"]\nprocess_noise = {QW!r}\n')
        path = _study(d, controllers=lqg)
        (d / "m.toml").write_text(MODEL.replace('coordinates = "ground"',
                                                f'coordinates = "{coords}"'))
        st = rt.load_study(path)
        got[coords] = stationary_response(st.plant, st.controllers[0], st.options,
                                          st.excitations)
    for out in ("floor1.drift", "floor1.acc", "tmd.stroke", "tmd.force"):
        assert got["interstory"].rms[out] == pytest.approx(got["ground"].rms[out], rel=1e-10)
        assert got["interstory"].rms_without_noise[out] == pytest.approx(
            got["ground"].rms_without_noise[out], rel=1e-10)
