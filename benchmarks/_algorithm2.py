"""The paper's Algorithm 2 as published, for the benchmarks that reproduce it or compare with it.

``gait score`` no longer runs it (issue #18: it needs several walking speeds per scored subject; see
docs/validation.md "Clinical validity"): a new subject's Step 1 (Eq. 5) and constraint (Eq. 10) per
phase, the APD of Eq. (11), and the label above ``exp(mean + 2 SD)`` of the leave-one-subject-out log
APDs, each training subject scored the same way against Step 2 re-solved without it.  The fitted
model must still hold its Step-1 components (an in-process fit, not a loaded file).
"""

from __future__ import annotations

from dataclasses import dataclass
from types import SimpleNamespace

import numpy as np

from gaitcli.apd import approximate_policy_difference, fit_phases, template_difference
from gaitcli.samples import Samples


@dataclass(frozen=True)
class PaperReference:
    """A fitted :class:`gaitcli.model.ReferenceModel` with the paper's Algorithm-2 calibration."""

    model: object
    n_rbf: dict
    mean_log: float
    sd_log: float
    z_threshold: float = 2.0

    @property
    def threshold(self) -> float:
        return float(np.exp(self.mean_log + self.z_threshold * self.sd_log))

    def apd(self, S: Samples, policy=None) -> float:
        """Eq. (11) with Step 1 + Eq. (10) on ``S`` (one subject and side)."""
        policy = policy or self.model.policy_
        fits = fit_phases(S, self.model.step1, self.n_rbf, prior=policy.predict)
        return approximate_policy_difference(fits, policy.predict, self.model.sigma2_ref_).value

    def score(self, S: Samples) -> SimpleNamespace:
        """APD, label, z and the Eq. (3) template differences (on every sample, as the paper)."""
        value = self.apd(S)
        m = self.model
        z = float((np.log(value) - self.mean_log) / self.sd_log)
        return SimpleNamespace(apd=value, label="abnormal" if value > self.threshold else "normal", z=z,
                               baselines={name: template_difference(S, t.predict, m.sigma2_ref_).value
                                          for name, t in (("linear", m.linear_), ("rbf", m.rbf_))})


def paper_reference(model, S_ref: Samples) -> PaperReference:
    """Step-1 RBFs per phase (median of training's cross-validated choices) and the LOSO calibration."""
    phases = sorted({k for _, _, k in model.components_})
    n_rbf = {k: int(np.median([c.n_rbf for (_, _, kk), c in model.components_.items() if kk == k])) for k in phases}
    ref = PaperReference(model, n_rbf, 0.0, 1.0)
    groups = sorted({key[:2] for key in model.components_})
    logs = []
    for i, (subject, side) in enumerate(groups):
        own = S_ref.select((S_ref.subject == S_ref.subjects.index(subject)) & (S_ref.side == side))
        logs.append(np.log(ref.apd(own, model.policy_.without(i))))
    return PaperReference(model, n_rbf, float(np.mean(logs)), float(np.std(logs, ddof=1)))
