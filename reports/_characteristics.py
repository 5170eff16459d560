"""The measured characteristics a certificate reports, each with U (k = 2) and a decision.

For each group of runs (``as found``; ``after compensation``: a compensated
command measured again) and each characteristic, the worst run gives the value.
Only measured poses enter: no characteristic depends on a model prediction.

Uncertainty of a characteristic (GUM, JCGM 100), two contributions combined in
quadrature, sensitivity 1 each:

- instrument (type B): the standard uncertainty of the measured pose, from the
  6×6 pose covariance (the instrument's constant and distance terms and the
  target fits, propagated through frames and pose); taken in the worst
  direction and as fully correlated between cycles, so averaging over cycles
  does not reduce it;
- cycles (type A): the finite number of cycles n (the barycentre's standard
  uncertainty for AP and AT, the sampling uncertainty of l̄ + 3 S_l for RP and RT).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ._context import (
    AS_FOUND,
    AS_LEFT,
    DOF_NAMES,
    REFINED,
    Context,
    InstrumentTerm,
    group_of,
    instrument_terms,
)
from ._spec import CHARACTERISTICS, Decision, decide


@dataclass(frozen=True)
class Contribution:
    """One line of an uncertainty budget."""

    name: str
    kind: str             # "A" or "B"
    u: float              # standard uncertainty, the characteristic's unit
    sensitivity: float = 1.0

    @property
    def contribution(self) -> float:
        """|c_i| u(x_i)."""
        return abs(self.sensitivity) * self.u


@dataclass(frozen=True)
class Result:
    """One characteristic of one run group.

    Attributes
    ----------
    key : str
        Characteristic key (``AT_p_mm``; see ``reports.CHARACTERISTICS``).
    group : str
        ``as found`` or ``after compensation``.
    value : float
        The worst value over the group's runs (absolute value for AP_a,b,c).
    run : str
        The run that gave it.
    cycles : int
        Cycles n of that run.
    points : int
        Poses or path points the maximum runs over.
    contributions : tuple of Contribution
    limit : float or None
    decision : Decision
    """

    key: str
    group: str
    value: float
    run: str
    cycles: int
    points: int
    contributions: tuple[Contribution, ...]
    limit: float | None
    decision: Decision

    @property
    def unit(self) -> str:
        """``mm`` or ``deg``."""
        return CHARACTERISTICS[self.key].unit

    @property
    def standard_u(self) -> float:
        """Combined standard uncertainty u_c."""
        values = [c.contribution for c in self.contributions]
        return float(math.sqrt(sum(v * v for v in values))) if values else float("nan")

    @property
    def expanded_u(self) -> float:
        """U = 2 u_c."""
        return 2.0 * self.standard_u


def _candidates(ctx: Context, name: str) -> list[tuple[str, float, int, int, tuple[Contribution, ...]]]:
    """(key, value, cycles, points, contributions) of every characteristic of one run."""
    run = ctx.run(name)
    unknown = [InstrumentTerm("instrument (pose covariance)", "B", float("nan"), np.full(6, np.nan))]
    terms = instrument_terms(run) or unknown
    # a pose test takes its orientation deviations as small rotations about the base axes
    turns = (instrument_terms(run, rotation=True) or unknown) if name in ctx.poses else terms

    def instr(dof: int | None, rotation: bool = False) -> tuple[Contribution, ...]:
        """Return the instrument lines: the position in its worst direction (None) or one DOF."""
        return tuple(Contribution(t.name, t.kind, float(t.u_position_mm if dof is None else t.u_dof[dof]))
                     for t in (turns if rotation else terms))

    def cycles_c(u: float, n: int) -> Contribution:
        return Contribution(f"cycles (n = {n})", "A", float(u))

    out = []
    pose = ctx.poses.get(name)
    if pose is not None:
        j = int(np.argmax(pose.ap_p_mm))
        out.append(("AP_p_mm", float(pose.ap_p_mm[j]), int(pose.cycles[j]), pose.poses,
                    (*instr(None), cycles_c(pose.ap_p_sampling_mm[j], int(pose.cycles[j])))))
        j = int(np.argmax(pose.rp_l_mm))
        out.append(("RP_l_mm", float(pose.rp_l_mm[j]), int(pose.cycles[j]), pose.poses,
                    (*instr(None), cycles_c(pose.rp_l_sampling_mm[j], int(pose.cycles[j])))))
        for a, axis in enumerate("abc"):
            ap = np.abs(pose.ap_orientation_deg[:, a])
            j = int(np.argmax(ap))
            out.append((f"AP_{axis}_deg", float(ap[j]), int(pose.cycles[j]), pose.poses,
                        (*instr(3 + a, True), cycles_c(pose.ap_orientation_sampling_deg[j, a],
                                                       int(pose.cycles[j])))))
            j = int(np.argmax(pose.rp_orientation_deg[:, a]))
            out.append((f"RP_{axis}_deg", float(pose.rp_orientation_deg[j, a]), int(pose.cycles[j]),
                        pose.poses, (*instr(3 + a, True), cycles_c(pose.rp_orientation_sampling_deg[j, a],
                                                                   int(pose.cycles[j])))))
    path = ctx.paths.get(name)
    if path is not None:
        n = path.cycles
        if math.isfinite(path.at_p_normal_mm):
            out.append(("AT_p_mm", path.at_p_normal_mm, n, path.normal_points,
                        (*instr(None), cycles_c(path.at_p_normal_sampling_mm, n))))
        if math.isfinite(path.rt_p_normal_mm):
            out.append(("RT_p_mm", path.rt_p_normal_mm, n, path.normal_points,
                        (*instr(None), cycles_c(path.rt_p_normal_sampling_mm, n))))
        points_o = path.normal_points if path.orientation_pairing == "normal plane" else path.points
        for a, axis in enumerate("abc"):
            if math.isfinite(path.at_orientation_deg[a]):
                out.append((f"AT_{axis}_deg", float(path.at_orientation_deg[a]), n, points_o,
                            (*instr(3 + a), cycles_c(path.at_orientation_sampling_deg[a], n))))
            if math.isfinite(path.rt_orientation_deg[a]):
                out.append((f"RT_{axis}_deg", float(path.rt_orientation_deg[a]), n, points_o,
                            (*instr(3 + a), cycles_c(path.rt_orientation_sampling_deg[a], n))))
    stats = ctx.stats.get(name)
    if stats is not None and stats.n_frames:
        for d, dof in enumerate(DOF_NAMES):
            unit = "mm" if d < 3 else "deg"
            out.append((f"max_error_{dof}_{unit}", float(stats.max_ae[d]), 1, stats.n_frames,
                        instr(d)))
    return out


def characteristics(ctx: Context) -> list[Result]:
    """Every characteristic measured in the campaign, worst run per group, in catalogue order.

    Parameters
    ----------
    ctx : Context

    Returns
    -------
    list of Result
    """
    best: dict[tuple[str, str], tuple[str, float, int, int, tuple[Contribution, ...]]] = {}
    for run in ctx.inputs.runs:
        group = group_of(run)
        if group == REFINED:  # scored against its learnt command: see the refinement section
            continue
        for key, value, cycles, points, contributions in _candidates(ctx, run.name):
            if not math.isfinite(value):
                continue
            current = best.get((group, key))
            if current is None or value > current[1]:
                best[(group, key)] = (run.name, value, cycles, points, contributions)
    out = []
    order = list(CHARACTERISTICS)
    for group in (AS_FOUND, AS_LEFT):
        for key in order:
            if (group, key) not in best:
                continue
            run, value, cycles, points, contributions = best[(group, key)]
            limit = ctx.spec.limits.get(key)
            u = 2.0 * math.sqrt(sum(c.contribution ** 2 for c in contributions))
            out.append(Result(key, group, value, run, cycles, points, contributions, limit,
                              decide(value, u, limit, ctx.spec.rule)))
    return out


def headline(results: list[Result], spec_keys: set[str]) -> list[Result]:
    """Return the results page 1 shows: position, a pose test's orientation, and every specified one."""
    main = {"AP_p_mm", "RP_l_mm", "AT_p_mm", "RT_p_mm",   # and a pose test's orientation counterparts
            "AP_a_deg", "AP_b_deg", "AP_c_deg", "RP_a_deg", "RP_b_deg", "RP_c_deg"}
    return [r for r in results if r.key in main or r.key in spec_keys]
