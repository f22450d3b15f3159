"""
An evaluation table: controllers over a small record suite
==========================================================

``reatool evaluate`` runs every controller of a study, and its baseline, on every record
of a suite and reports the benchmark criteria (J1–J17 of Ohtori et al. 2004, the
regeneration criteria R1–R3) normalised by the baseline.  Here: the quickstart's SDOF
structure with its mass damper (``studies/ex5_2_quake.toml``: passive and LQR, the
linear model) on four records of the FEMA P695 far-field set (the two Northridge
pairs, the optional extra ``reatool[records]``), each scaled to a peak ground
acceleration of 0.3 g and cut to 15 s (a quick form; the shipped
``studies/eval_*.toml`` use the whole set).
"""

# %%
# A suite file: bare numbers SI, strings with their own unit.
import tempfile
from pathlib import Path

import pandas as pd

from reatool.cli.examples import example_path
from reatool.evaluation import evaluation_json, run_evaluation

suite = Path(tempfile.mkdtemp()) / "northridge.toml"
suite.write_text('''
name = "FEMA P695 far-field: the Northridge pairs, 0.3 g"
fema_p695 = "far-field"
select = ["RSN953_*", "RSN960_*"]
max_duration = "15 s"
scale_to = { pga = "0.3 g" }
''')

setup, store = run_evaluation(example_path("studies/ex5_2_quake.toml"), suite,
                              criteria=["J1", "J2", "J3", "J11", "J12", "R1", "R3"])
result = evaluation_json(store.signature, store.records)
print("baseline:", result["baseline"])
for name, text in result["criteria"].items():
    print(f"  {name}: {text}")

# %%
# Every run's criteria (one row per record and controller) ...
rows = pd.DataFrame([{"record": r["record"], "controller": r["controller"], **r["criteria"]}
                     for r in result["runs"]])
print(rows.round(3).to_string(index=False))

# %%
# ... and the suite's summary: the median (and the maximum) over the records.  The
# structure's period (6.3 s) lies far above where these records carry their energy, and
# the LQR (Ex. 5.1's weights, designed for the wind) drives the damper hard: it lowers
# the drift on one record only and raises the floor acceleration on all of them — what
# an evaluation over a suite is for.
summary = pd.DataFrame({c: {j: s["median"] for j, s in crit.items()}
                        for c, crit in result["summary"].items()})
print("median over the records\n", summary.round(3).to_string())
worst = pd.DataFrame({c: {j: s["max"] for j, s in crit.items()}
                      for c, crit in result["summary"].items()})
print("maximum over the records\n", worst.round(3).to_string())
