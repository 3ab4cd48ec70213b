"""Well-posedness of a sensor configuration for the augmented-state UIO.

For the augmented pair (Abar, Cbar) of discrete.AugmentedSystem (random-walk fault), in
physically scaled coordinates, we report

* rank F_s (must equal q: every faulty sensor is a distinct measured output),
* the rank of the observability matrix,
* the PBH margin: min over the eigenvalues lambda of S^-1 Abar0 with |lambda| >= lambda_min of
  sigma_min([lambda I - S^-1 Abar0; Cbar]) (zero = that mode is unobservable),
* the disturbance-decoupling rank condition of the paper (rank(C D) = rank(D), Eq. 21/32).

A configuration whose PBH margin is below ``min_pbh_margin`` is refused with IllPosedError.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .discrete import STATE_LABELS, AugmentedSystem, SensorConfig


class IllPosedError(ValueError):
    """The estimator configuration cannot estimate the requested faults."""


@dataclass
class Analysis:
    sensors: SensorConfig
    rank_Fs: int
    n_aug: int
    observability_rank: int
    pbh_margin: float
    pbh_per_mode: list = field(default_factory=list)   # (|lambda|, margin, dominant state)
    rank_D: int = 1
    rank_CD: int = 0
    sigma_CD: float = 0.0
    lambda_min: float = 0.9

    @property
    def decoupling_possible(self) -> bool:
        return self.rank_CD == self.rank_D

    def summary(self) -> str:
        s = self.sensors
        lines = [
            f"sensor configuration: measured {list(s.measured)}, faulty {list(s.faulty)}",
            f"  rank F_s                  = {self.rank_Fs} (need {len(s.faulty)})",
            f"  observability rank        = {self.observability_rank} of {self.n_aug}",
            f"  PBH margin (|lambda|>={self.lambda_min}) = {self.pbh_margin:.3e}",
        ]
        for lam, m, lab in self.pbh_per_mode:
            lines.append(f"    mode |lambda| = {lam:.6f} ({lab:>13s}): margin {m:.3e}")
        lines.append(f"  disturbance decoupling: rank(D) = {self.rank_D}, rank(C D) = {self.rank_CD} "
                     f"(sigma = {self.sigma_CD:.2e}) -> exact decoupling "
                     f"{'possible' if self.decoupling_possible else 'impossible: H-infinity attenuation used'}")
        return "\n".join(lines)


def _rank(M: np.ndarray, rtol: float = 1e-9) -> int:
    s = np.linalg.svd(M, compute_uv=False)
    return int(np.sum(s > rtol * max(s[0], 1.0))) if s.size else 0


def analyze(aug: AugmentedSystem, sensors: SensorConfig, sxbar: np.ndarray, sy: np.ndarray,
            D_d: np.ndarray, lambda_min: float = 0.9) -> Analysis:
    """Analyse the augmented pair in scaled coordinates (see module docstring)."""
    Tx = np.diag(sxbar)
    A = np.linalg.solve(Tx, aug.Abar @ Tx)
    C = np.diag(1.0 / sy) @ aug.Cbar @ Tx
    n = A.shape[0]
    rank_fs = _rank(sensors.Fs)
    O = np.vstack([C @ np.linalg.matrix_power(A, i) for i in range(n)])
    obs_rank = _rank(O, 1e-12)
    lam, vecs = np.linalg.eig(A)
    per_mode = []
    for i, l in enumerate(lam):
        if abs(l) < lambda_min:
            continue
        M = np.vstack([l * np.eye(n) - A, C])
        m = float(np.linalg.svd(M, compute_uv=False)[-1])
        v = np.abs(vecs[:, i])
        dom = int(np.argmax(v[:4])) if v[:4].max() > 1e-6 * v.max() else 4 + int(np.argmax(v[4:]))
        lab = STATE_LABELS[dom] if dom < 4 else "fault:" + sensors.faulty[dom - 4]
        per_mode.append((float(abs(l)), m, lab))
    margin = min((m for _, m, _ in per_mode), default=float("inf"))
    Dn = D_d / np.asarray(sxbar[:4])
    Cx = np.diag(1.0 / sy) @ sensors.C @ np.diag(sxbar[:4])
    CD = Cx @ Dn
    sig = float(np.linalg.norm(CD))
    return Analysis(sensors=sensors, rank_Fs=rank_fs, n_aug=n, observability_rank=obs_rank,
                    pbh_margin=margin, pbh_per_mode=per_mode, rank_D=_rank(Dn.reshape(-1, 1)),
                    rank_CD=_rank(CD.reshape(-1, 1), 1e-6) if sig > 1e-6 * np.linalg.norm(Dn) else 0,
                    sigma_CD=sig, lambda_min=lambda_min)


def require_well_posed(a: Analysis, min_pbh_margin: float) -> None:
    """Raise IllPosedError, saying what to change, unless the configuration is well posed."""
    s = a.sensors
    if a.rank_Fs < len(s.faulty):
        raise IllPosedError(
            f"rank F_s = {a.rank_Fs} < {len(s.faulty)}: faulty_sensors {list(s.faulty)} "
            "must be distinct measured outputs")
    if a.pbh_margin < min_pbh_margin:
        weak = [lab for _, m, lab in a.pbh_per_mode if m < min_pbh_margin]
        hint = []
        if "position" not in s.measured:
            hint.append("add 'position' to measured_outputs (the estimator then reads it, and through "
                        "the state estimate it reaches the control law)")
        if len(s.faulty) > 1:
            hint.append("estimate fewer faults at once")
        hint.append(f"or remove {list(s.faulty)} from faulty_sensors")
        raise IllPosedError(
            f"sensor configuration measured={list(s.measured)} faulty={list(s.faulty)} is ill posed: "
            f"PBH margin {a.pbh_margin:.2e} < min_pbh_margin {min_pbh_margin:.1e} "
            f"(weakly observable mode(s): {', '.join(weak)}). The fault cannot be told apart "
            f"from the slow state it masks. To fix: " + "; ".join(hint) + ".")
