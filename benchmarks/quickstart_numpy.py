"""What a user writes instead of ``reatool run studies/quickstart.toml --no-plots``.

The dissertation's SDOF structure with a tuned mass damper (Ex. 4.1, models/sdof_tmd.toml without
its Bouc–Wen table) under the dissertation's wind, passive and LQR (Q = diag(2000, 1, 1, 1),
R = 0.1 in kip and inches: dissertation Ex. 5.1), 100 s at dt = 0.01 s with the controller
sampled every 0.1 s (zero-order hold): the equations written by hand, scipy's CARE, the
exact zero-order-hold step (``expm`` of the augmented matrix, input and wind held over
each step), and the peak and RMS of the floor's displacement and the damper's stroke.
benchmarks/bench_scale.py times this script against the command (start-up included).
"""

import numpy as np
import scipy.linalg as sla

ms, cs, ks = 104.0, 2.08, 104.0  # kip s^2/in, kip s/in, kip/in
md, cd, kd = 2.08, 0.137, 1.73
# states [zs, zd, zs', zd'] (zd relative to the structure), input u on the damper
A = np.array([[0, 0, 1, 0], [0, 0, 0, 1],
              [-ks / ms, kd / ms, -cs / ms, cd / ms],
              [ks / ms, -kd * (1 / md + 1 / ms), cs / ms, -cd * (1 / md + 1 / ms)]])
B = np.array([[0], [0], [-1 / ms], [1 / md + 1 / ms]])
H = np.array([[0], [0], [1 / ms], [-1 / ms]])

P = sla.solve_continuous_are(A, B, np.diag([2000.0, 1, 1, 1]), np.array([[0.1]]))
K_lqr = np.linalg.solve(np.array([[0.1]]), B.T @ P)

dt, n_sub, n = 0.01, 10, 10000
M = np.zeros((6, 6))
M[:4, :4], M[:4, 4:5], M[:4, 5:6] = A, B, H
E = sla.expm(M * dt)
Phi, Gu, Gw = E[:4, :4], E[:4, 4], E[:4, 5]
t = np.arange(n) * dt
wind = 9.75 * (3 * np.sin(t) + 7 * np.sin(2 * t) + 5 * np.sin(3 * t) + 4 * np.sin(4 * t))

for name, K in (("passive", np.zeros((1, 4))), ("LQ", K_lqr)):
    x = np.zeros(4)
    X = np.empty((n, 4))
    u = 0.0
    for k in range(n):
        if k % n_sub == 0:
            u = -(K @ x)[0]
        X[k] = x
        x = Phi @ x + Gu * u + Gw * wind[k]
    disp, stroke = X[:, 0], X[:, 1]
    print(f"{name:8s} floor1.disp peak {np.abs(disp).max():.4f} rms "
          f"{np.sqrt(np.mean(disp ** 2)):.4f}  tmd.stroke peak {np.abs(stroke).max():.4f} "
          f"rms {np.sqrt(np.mean(stroke ** 2)):.4f} (in)")
