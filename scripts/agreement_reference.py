"""Reference values for gazelab's agreement statistics (`stats::agreement`), from the
independent implementations labs use: statsmodels (Cohen's and Fleiss' kappa), the
`krippendorff` package (alpha, interval data) and pingouin (ICC(2,1)). The data sets are
written out here and in the Rust tests alike; the printed values are the tests' expectations.

    /var/tmp/pm/bin/pip install statsmodels krippendorff pingouin
    /var/tmp/pm/bin/python scripts/agreement_reference.py
"""
import json

import krippendorff
import numpy as np
import pandas as pd
import pingouin
from statsmodels.stats.inter_rater import aggregate_raters, cohens_kappa, fleiss_kappa

# Two annotators' presence of a region per frame (1 present, 0 not), and a state with
# three values.
A = [1, 1, 1, 0, 0, 1, 1, 0, 1, 1, 0, 0, 1, 1, 1, 0, 1, 0, 0, 1]
B = [1, 1, 0, 0, 0, 1, 1, 0, 1, 0, 0, 1, 1, 1, 1, 0, 1, 0, 1, 1]
S1 = [0, 1, 2, 2, 1, 0, 0, 1, 2, 2, 1, 1, 0, 2]
S2 = [0, 1, 2, 1, 1, 0, 2, 1, 2, 2, 0, 1, 0, 2]
# Three annotators' state per frame, for Fleiss.
R3 = [[0, 0, 0], [0, 0, 1], [1, 1, 1], [1, 1, 0], [2, 2, 2], [2, 1, 2], [0, 0, 0], [1, 2, 1],
      [2, 2, 2], [0, 1, 0], [1, 1, 1], [0, 0, 2]]
# Distances (m) per frame by three annotators, one missing value; and two annotators'
# angles for the ICC.
D = [[1.0, 1.2, 2.5, 3.1, None, 2.0, 1.1, 4.0],
     [1.1, 1.0, 2.7, 3.0, 1.8, 2.2, 1.0, 3.6],
     [0.9, 1.3, 2.4, None, 1.9, 2.1, 1.4, 3.9]]
ANG = [[10.0, 20.0], [30.0, 18.0], [-20.0, -5.0], [45.0, 60.0], [0.0, 12.0], [15.0, 4.0],
       [60.0, 40.0], [-40.0, -25.0]]


def table(a, b, k):
    t = np.zeros((k, k))
    for x, y in zip(a, b):
        t[x, y] += 1
    return t


out = {
    "cohen_presence": cohens_kappa(table(A, B, 2)).kappa,
    "cohen_state": cohens_kappa(table(S1, S2, 3)).kappa,
    "fleiss_state": fleiss_kappa(aggregate_raters(np.array(R3))[0], method="fleiss"),
    "krippendorff_interval": krippendorff.alpha(
        reliability_data=np.array([[np.nan if v is None else v for v in r] for r in D]),
        level_of_measurement="interval"),
}
long = pd.DataFrame([(i, r, v) for i, row in enumerate(ANG) for r, v in enumerate(row)],
                    columns=["frame", "annotator", "angle"])
icc = pingouin.intraclass_corr(data=long, targets="frame", raters="annotator", ratings="angle")
# pingouin 0.7 names ICC(2,1) (two-way random, absolute agreement, one rater) "ICC(A,1)".
out["icc2_1"] = float(icc.set_index("Type").loc["ICC(A,1)", "ICC"])
print(json.dumps({k: float(v) for k, v in out.items()}, indent=1))
