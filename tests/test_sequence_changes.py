"""Sequence changes along EduBot branches: candidate words, crossings and typed ends.

* candidate words (no solves): a grazing guard inserted with the events that
  bring its leg back (a bounce ``LO2 TD2 MC2``), a bounce removed where its
  segment shrank to zero, two events of different legs swapped;
* a swap crossed (``edubot`` preset, k1 down through 972.75: both legs land at
  once and TD1, TD2 change order): every point admissible, the orbits of both
  words meet at the located point, the simulator confirms the orbit beyond;
* a typed end (``edubot`` preset, dominant gait, k1 up to 1214.28, where LO2
  grazes in the stance of both legs): no word has an orbit beyond, the
  simulator's map beyond follows another word and jumps, and the evidence is
  stored and survives a save and load.

Tolerances: the BVP solves to 1e-12 and the simulator runs at rtol 1e-12, so a
fixed point of the simulator's map is one to 1e-8 (``FIXED_POINT_TOL``).
"""

import math

import numpy as np
import pytest
import scipy.optimize
from edubot_opt_problems.edubot import EDUBOT, edubot_model

from edubot_opt.continuation import BranchStatus, ContinuationOptions, continue_gait
from edubot_opt.continuation.sequence import (
    CROSSING_TOL,
    FIXED_POINT_TOL,
    SequenceEnd,
    reposed_words,
)
from edubot_opt.io.persistence import load_branch, save_branch
from edubot_opt.orbit.gaits import solve_gait
from edubot_opt.orbit.transcription import Schedule
from edubot_opt.sim.returnmap import ReturnMap
from edubot_opt.sim.simulate import SimOptions

P = EDUBOT.resolve()
HI = SimOptions(rtol=1e-12, atol=1e-14)
ONE_STANCE = ("TD1", "TD2", "MC2", "MC1", "LO1", "LO2", "TD2")
BOUNCE = ("TD1", "TD2", "MC2", "MC1", "LO2", "TD2", "LO1", "MC2", "LO2", "TD2")


def schedules(system, candidates):
    """The candidate words that are schedules of ``system``, with how they were found."""
    out = []
    for how, word, _ in candidates:
        try:
            Schedule.from_sequence(system, word, "symmetry")
        except Exception:  # noqa: BLE001 - not a schedule of the model
            continue
        out.append((how, word))
    return out


@pytest.fixture(scope="module")
def damped():
    return edubot_model("damped")


# ============================================================ candidate words
def test_grazing_guard_is_inserted_with_the_events_that_bring_its_leg_back(damped):
    # LO2 grazes in segment 3 (A:ext/ext, before LO1): leg 2 lifts off, lands again
    # (TD2) and needs MC2 before its final LO2; MC2 before or after LO1
    got = schedules(damped, reposed_words(damped, ONE_STANCE, "guard", 3, "LO2", "symmetry"))
    words = [w for how, w in got if how == "graze"]
    assert BOUNCE in words
    assert ("TD1", "TD2", "MC2", "MC1", "LO2", "TD2", "MC2", "LO1", "LO2", "TD2") in words
    # and the plain reordering: LO2 before LO1 (events of different legs swapped)
    assert ("reorder", ("TD1", "TD2", "MC2", "MC1", "LO2", "LO1", "TD2")) in got


def test_bounce_whose_segment_shrinks_to_zero_is_removed(damped):
    # segment 4 of BOUNCE (A:ext/air, between LO2 and TD2) reaching zero duration: the
    # bounce LO2 TD2 and the MC2 that closes leg 2's excursion go
    got = schedules(damped, reposed_words(damped, BOUNCE, "duration", 4, None, "symmetry"))
    assert ("removal", ONE_STANCE) in got


def test_events_of_different_legs_are_swapped_where_a_duration_reaches_zero(damped):
    got = schedules(damped, reposed_words(damped, ONE_STANCE, "duration", 4, None, "symmetry"))
    assert ("swap", ("TD1", "TD2", "MC2", "MC1", "LO2", "LO1", "TD2")) in got


# ================================================================ a swap crossed
@pytest.fixture(scope="module")
def swap_branch(damped):
    sol = solve_gait(damped, {**P, "k1": 980.0}, [-0.32, 0.02, -0.77], sequence=ONE_STANCE)
    assert sol.success, sol.message
    return continue_gait(sol, "k1", to=965.0)


def test_swap_of_touchdowns_is_crossed_continuously(damped, swap_branch):
    br = swap_branch
    assert br.status is BranchStatus.COMPLETED, br.message
    (sp,) = [s for s in br.special_points if s.type == "sequence_change"]
    assert sp.info["end"] == SequenceEnd.CONTINUED.value and sp.info["continued"] is True
    new = tuple(sp.info["new_sequence"])
    assert new == ("TD2", "TD1", "MC2", "MC1", "LO1", "LO2", "TD1")
    for pt in br.points:
        assert pt.solution is not None and pt.solution.success, pt.solution.message
        assert pt.residual <= 1e-12 and pt.error_estimate <= 1e-9
    # the two words' orbits at the located point: the new word's orbit corrected back to
    # k1_c (durations unbounded) starts (TD2) where the old one's first segment ends. They
    # are not one orbit to rounding: the point is located where the first segment lasts
    # min_duration = 1e-9 s, not 0, and over it the two words integrate different vector
    # fields (leg 1 or leg 2 pushing with its damper: |f_A:comp/air - f_A:air/comp| = 2 w
    # F / J ~ 25 in thd), so they differ by up to 1e-9 x 25 = 2.5e-8 (measured 9.8e-9)
    assert sp.info["crossing_gap"] <= 2.5e-8
    assert CROSSING_TOL >= sp.info["crossing_gap"]
    # the simulator's map confirms the first orbit beyond (and the last) to FIXED_POINT_TOL
    for pt in (next(p for p in br.points if p.sequence == new), br.points[-1]):
        rm = ReturnMap(damped, {**P, "k1": pt.param}, options=HI)
        assert np.max(np.abs(rm(pt.q0) - pt.q0)) <= FIXED_POINT_TOL
        assert rm.evaluate(pt.q0).events == list(new)


# ============================================================ a typed end
@pytest.fixture(scope="module")
def lo2_graze(damped, tmp_path_factory):
    sol = solve_gait(damped, {**P, "k1": 1208.0}, [-0.2412, 0.1252, -0.7152],
                     sequence=ONE_STANCE)
    assert sol.success, sol.message
    br = continue_gait(sol, "k1", to=1300.0, options=ContinuationOptions(ds=0.005))
    path = tmp_path_factory.mktemp("graze") / "branch.json"
    save_branch(br, path)
    return br, load_branch(path)


@pytest.mark.slow
def test_lo2_grazing_is_a_typed_end_with_its_evidence(damped, lo2_graze):
    br, _ = lo2_graze
    assert br.status is BranchStatus.RETURN_MAP_DISCONTINUITY, br.message
    sp = br.special_points[-1]
    assert sp.type == "sequence_change" and sp.info["end"] == br.status.value
    # measured 1214.278055 (the main branch's end before the end types)
    assert sp.param == pytest.approx(1214.278055, abs=1e-5)
    info = sp.info
    # words tried on both sides, each with its BVP outcome; none continues the branch
    assert info["tried_beyond"] and info["tried_before"]
    assert not any(r["success"] for r in info["tried_beyond"])
    assert BOUNCE in {tuple(r["word"]) for r in info["tried_beyond"]}
    for r in info["tried_beyond"] + info["tried_before"]:
        assert r["message"] and isinstance(r["success"], bool)
    # the simulator beyond: from the old word's orbit there it fires the grazing LO2,
    # lands in another word and jumps far (measured 1.8 in the chart), while on the
    # branch's side its map returns the branch's orbit to 1e-10; no fixed point nearby
    sim = info["simulator_beyond"]
    assert sim["word_at_start"] != list(ONE_STANCE)
    assert sim["word_at_start"][:5] == ["TD1", "TD2", "MC2", "MC1", "LO2"]
    assert sim["residual_at_start"] > 1e-2
    assert sim["residual_before"] < 1e-9
    assert not sim["fixed_point"]
    assert sim["residual"] > FIXED_POINT_TOL or sim.get("spurious")
    assert sim["param"] > sp.param
    # every branch point stays admissible up to the end
    for pt in br.points:
        assert pt.solution is not None and pt.solution.success


@pytest.mark.slow
def test_typed_end_and_its_evidence_survive_save_and_load(lo2_graze):
    br, back = lo2_graze
    assert back.status is br.status and back.message == br.message
    a, b = br.special_points[-1].info, back.special_points[-1].info
    assert b["end"] == a["end"]
    assert b["tried_beyond"] == a["tried_beyond"] and b["tried_before"] == a["tried_before"]
    for k, v in a["simulator_beyond"].items():
        w = b["simulator_beyond"][k]
        assert w == v or (isinstance(v, float) and math.isnan(v) and math.isnan(w))
    assert len(back.partners) == len(br.partners)


def test_simulator_has_no_fixed_point_just_beyond_the_lo2_graze(damped):
    """Independent of the continuation: just beyond k1 = 1214.278 the simulator's map has no
    fixed point near the branch's last orbit (the branch's orbit on the near side is one; the map
    jumps where the orbit grazes, so even 0.3 N/m before the point hybr needs to start close)."""
    q_end = np.array([-0.240159, 0.12725101, -0.71669192])  # the located point (1e-8)
    fine = SimOptions(rtol=1e-12, atol=1e-14, max_step=2e-4)
    before = ReturnMap(damped, {**P, "k1": 1214.2}, options=fine)
    ref = scipy.optimize.root(lambda q: before(q) - q, q_end, method="hybr",
                              options={"xtol": 1e-12})
    assert np.max(np.abs(ref.fun)) <= FIXED_POINT_TOL, ref.message
    assert before.evaluate(ref.x).events == list(ONE_STANCE)
    beyond = ReturnMap(damped, {**P, "k1": 1215.5}, options=fine)
    r = beyond.evaluate(ref.x)
    # 1.3 N/m beyond, the branch's last orbit is 2.4e-3 from being returned (measured)
    assert np.max(np.abs(r.q - ref.x)) > 1e-3

    def F(q):
        e = beyond.evaluate(q)
        return e.q - q if e.success else np.full(3, 10.0)

    # no fixed point in a neighbourhood: hybr from the branch's orbit and from points 1e-4
    # around it stays at residuals far above the map's accuracy (measured >= 1.5e-3) or
    # leaves for the distant orbit in the bounce word (hd = -0.449, th = 0.153: another
    # branch, not this one's continuation)
    for dq in ([0, 0, 0], [1e-4, 0, 0], [0, 1e-4, 0], [0, 0, 1e-4]):
        root = scipy.optimize.root(F, ref.x + np.array(dq), method="hybr",
                                   options={"xtol": 1e-12})
        near = np.max(np.abs(root.x - ref.x)) < 1e-2
        assert not near or np.max(np.abs(F(root.x))) > 1e-6


# ================================================================ persistence
def test_partner_branches_are_saved_and_loaded(swap_branch, tmp_path):
    """A branch's partners (here the branch itself, as a stand-in) go into the file nested in
    its payload and come back with their points; the checksum covers them."""
    import copy

    br = copy.copy(swap_branch)
    partner = copy.copy(swap_branch)
    partner.points = swap_branch.points[:3]
    partner.special_points = []
    partner.partners = []
    br.partners = [partner]
    path = save_branch(br, tmp_path / "with_partner.json")
    back = load_branch(path)
    assert len(back.partners) == 1
    (p,) = back.partners
    assert [q.param for q in p.points] == [q.param for q in partner.points]
    for a, b in zip(p.points, partner.points, strict=True):
        np.testing.assert_array_equal(a.z0, b.z0)
        assert a.sequence == b.sequence
    assert back.partners[0].status is partner.status


def test_files_without_partners_still_load(swap_branch, tmp_path):
    """Files written before partners were stored (no ``partners`` key) load with none."""
    import json

    from edubot_opt.io.persistence import branch_from_document, payload_digest

    path = save_branch(swap_branch, tmp_path / "b.json")
    doc = json.loads(path.read_text())
    del doc["payload"]["partners"]
    doc["sha256"] = payload_digest(doc["payload"])
    back = branch_from_document(doc, "old file")
    assert back.partners == [] and len(back.points) == len(swap_branch.points)


def test_partner_is_continued_away_from_the_fold(damped):
    """The partner of a nonsmooth fold starts on the branch's side and runs the other way."""
    from edubot_opt.continuation.engine import PARTNER_POINTS, _Run
    from edubot_opt.continuation.sequence import SequenceChange

    sol = solve_gait(damped, {**P, "k1": 1000.0}, [-0.32, 0.02, -0.77], sequence=ONE_STANCE)
    assert sol.success, sol.message
    run = _Run(sol, "k1", 990.0, ContinuationOptions(), None, None, None)
    assert run.direction == -1.0
    partner = run.continue_partner(SequenceChange(SequenceEnd.NONSMOOTH_FOLD, "stand-in",
                                                  partner=sol, partner_mu=1000.0))
    assert partner.success, partner.message
    assert 2 <= len(partner.points) <= PARTNER_POINTS
    assert np.all(np.diff(partner.values) > 0) and partner.values[0] == 1000.0
