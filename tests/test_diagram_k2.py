"""The diagram at k1 -> k2: period-n families found by settling, the symmetric hop searched.

Issue 15, finishing items: the settling provider keeps orbits of any period up to
``SETTLE_MAX_PERIOD`` (the period-three rocking gait of ``edubot-paper`` at
``k1 = k2 = 2000``, multipliers of its three-half-stride map about 7.59e-3,
-8.8e-6, -2.4e-6), the end ``--to`` of the range is always sampled, and the
symmetric vertical hop is searched at ``k1 = k2``: recorded with the families it
meets where it exists (the conservative model at E0), with the reason where it
does not (``edubot``: no fixed point of the vertical map; ``edubot-paper``:
``B1 != B2``).
"""

import numpy as np
import pytest
from edubot_opt_problems.edubot import edubot_model

from edubot_opt.continuation import BranchStatus, ContinuationOptions
from edubot_opt.io.diagram_file import diagram_summary, load_diagram, save_diagram
from edubot_opt.model.presets import get_preset
from edubot_opt.paper.analysis import symmetric_hop_search
from edubot_opt.sim.returnmap import ReturnMap
from edubot_opt.sim.simulate import SimOptions
from edubot_opt.study.diagram import (
    DiagramOptions,
    DiagramStatus,
    PointOrbit,
    PointSearch,
    SearchStatus,
    SeedProvider,
    collect_diagram,
    sample_values,
    settled_start,
    settling_provider,
)

#: chart (hd, th, thd) from which edubot-paper at k1 = 2000 settles onto the period-3 gait
START = [-0.59, 0.0, 0.0]


@pytest.fixture(scope="module")
def damped():
    return edubot_model("damped")


@pytest.fixture(scope="module")
def k2000():
    return get_preset("edubot-paper").resolve({"k1": 2000.0})


# ------------------------------------------------------------------ pure pieces
def test_settled_start_finds_the_period_and_a_start_independent_of_the_phase():
    orbit = np.array([[0.0, 1.0], [2.0, 0.0], [1.0, 5.0]])
    it = np.vstack([np.full((4, 2), 9.0), np.tile(orbit, (5, 1))])
    n, start = settled_start(it, 1e-9, 8)
    assert n == 3 and start.tolist() == [2.0, 0.0]
    # entered one touchdown later: the same start
    n2, start2 = settled_start(it[:-1], 1e-9, 8)
    assert n2 == 3 and start2.tolist() == [2.0, 0.0]
    assert settled_start(it, 1e-9, 2) is None  # longer than max_period
    assert settled_start(it[:6], 1e-9, 8) is None  # not settled yet
    one = np.ones((5, 2))
    assert settled_start(one, 1e-9, 8)[0] == 1


def test_the_end_of_the_range_is_always_sampled():
    assert sample_values(1000.0, 2000.0, 1) == [2000.0]
    assert sample_values(1000.0, 2000.0, 3) == [1000.0, 1500.0, 2000.0]


# ------------------------------------------------------------------ period three at k1 = k2
def test_settling_provider_keeps_the_period_three_gait(damped, k2000):
    """The grid state of the brief settles onto the rocking gait: solved over three
    half-strides, stable, its multipliers those of the three-fold simulator map."""
    prov = settling_provider(damped, [START], settle=30)
    assert prov.name == "settle30p8"
    sols = list(prov.seeds(k2000))
    assert len(sols) == 1
    sol = sols[0]
    assert sol.success, sol.message
    assert sol.half_strides == 3 and sol.bvp.options.closing == "symmetry"
    mult = sorted(np.abs(sol.floquet().multipliers), reverse=True)
    assert mult[0] == pytest.approx(7.5914e-3, abs=2e-6)
    assert mult[1] < 1e-5 and mult[2] < 1e-5
    # a fixed point of the simulator's three-fold mirrored map (S applied once at the end)
    P = ReturnMap(damped, k2000, options=SimOptions(rtol=1e-12, atol=1e-14, t_max=15.0))
    r = P.evaluate(sol.q0, crossings=3)
    assert r.success and np.max(np.abs(r.q - sol.q0)) < 1e-8
    # the old provider's limit is still available: period <= 2 finds nothing here
    assert list(settling_provider(damped, [START], 30, max_period=2).seeds(k2000)) == []


@pytest.mark.slow
def test_the_period_three_family_is_continued_back_from_k1_equal_k2(damped, k2000, tmp_path):
    """From its seed at k1 = 2000 down to where it ends (about 3 min).

    It stays stable and of period three, and ends at k1 = 1966.92 where leg 2's
    liftoff grazes: a return-map discontinuity judged on the three-fold map."""
    opt = DiagramOptions(samples=1, continuation=ContinuationOptions(max_points=200))
    d = collect_diagram(damped, {**k2000, "k1": 1950.0}, "k1", 1950.0, 2000.0,
                        [settling_provider(damped, [START], 30)], opt)
    assert len(d.branches) == 1
    fam = d.branches[0]
    assert fam.period == 3 and fam.seed_param == 2000.0 and list(fam.halves) == ["down"]
    pts = fam.points
    assert all(p.stable and len(p.sequence) == 46 for p in pts)
    down = fam.halves["down"]
    assert down.status is BranchStatus.RETURN_MAP_DISCONTINUITY
    assert min(p.param for p in pts) == pytest.approx(1966.92, abs=0.01)
    change = [s for s in down.special_points if s.type == "sequence_change"][-1]
    assert change.info["simulator_beyond"]["crossings"] == 3
    assert len(change.info["simulator_beyond"]["word_at_start"]) > 40  # three half-strides
    path = save_diagram(d, tmp_path / "p3.json", damped)
    back = load_diagram(path)
    assert back.branches[0].period == 3
    assert diagram_summary(back)["branches"][0]["points"][0]["half_strides"] == 3


# ------------------------------------------------------------------ the symmetric hop
def _edubot(preset, **over):
    return get_preset(preset).resolve({"k1": 2000.0, **over})


def test_the_conservative_hop_is_recorded_as_the_end_of_the_suppressed_family(tmp_path):
    """Found at k1 = k2 = 2000 on E0 with its one-sided analysis (unstable), and met by the
    suppressed family (continued up from k1 = 1999): the hop is its k1 = k2 point."""
    from edubot_opt_problems.edubot import default_energy

    from edubot_opt.orbit.gaits import solve_gait

    cons = edubot_model("conservative")
    v = _edubot("edubot")
    hop = symmetric_hop_search(cons, v, "k1")
    assert hop.value == 2000.0

    def suppressed(params):
        return [solve_gait(cons, params, START, sequence="TD2 TD1 LO1 LO2 TD1",
                           energy=default_energy(params))]

    opt = DiagramOptions(samples=1, continuation=ContinuationOptions(max_points=60))
    d = collect_diagram(cons, {**v, "k1": 1999.0}, "k1", 1999.0, 2000.0,
                        [SeedProvider("suppressed", suppressed, (1999.0,))], opt,
                        searches=[hop])
    assert d.success, d.message
    (fam,) = d.branches
    (rec,) = d.searches
    (met,) = rec["families"]
    # interpolated between the family's points on either side of 2000 (steps of ~0.3 N/m):
    # within their change, far below the distance of other orbits (~1e-2)
    assert met["branch"] == fam.id and met["meets"]
    assert met["distance"] <= 1e-6 + met["bound"] and met["bound"] < 1e-3
    assert rec["status"] == "found" and rec["success"] and rec["stable"] is False
    assert rec["sequence"] == "TD1+TD2 LO1+LO2 TD2"
    assert rec["section"]["hd"] == pytest.approx(-0.59, abs=1e-9)
    assert abs(rec["section"]["th"]) < 1e-12 and abs(rec["section"]["thd"]) < 1e-12
    radii = {round(o["spectral_radius"], 4) for o in rec["one_sided"]["orders"] if o["occurs"]}
    assert radii == {2.7968}
    assert rec["one_sided"]["verdict"] == "unstable" and "unstable" in rec["message"]
    assert rec["touchdown"]["th"] == pytest.approx(0.0, abs=1e-12)
    # drawn as a star at k1 = 2000 on the family's curve, named in the legend
    from edubot_opt.viz.diagram import SEARCH_MARKER, plot_diagram

    fig = plot_diagram(d, "th", system=cons)
    stars = [ln for ln in fig.axes[0].get_lines() if ln.get_marker() == SEARCH_MARKER]
    assert len(stars) == 1 and stars[0].get_xdata()[0] == 2000.0
    legend = [t.get_text() for t in fig.axes[0].get_legend().get_texts()]
    assert "symmetric hop (unstable)" in legend
    # kept by the file, and not searched again on resuming
    path = save_diagram(d, tmp_path / "hop.json", cons)
    back = load_diagram(path)
    assert back.searches == [diagram_summary(d, cons)["searches"][0]]

    def fail(params):
        raise AssertionError("searched again")

    again = collect_diagram(cons, {**v, "k1": 1999.0}, "k1", 1999.0, 2000.0, [], opt,
                            previous=back, searches=[PointSearch("symmetric_hop", 2000.0, fail)])
    assert len(again.searches) == 1 and again.status is DiagramStatus.COMPLETED


@pytest.mark.parametrize("preset, fragment", [
    ("edubot", "the vertical return map has no fixed point"),
    ("edubot-paper", "B1 = 8 != B2 = 16"),
])
def test_a_damped_preset_records_why_there_is_no_hop(damped, preset, fragment):
    v = _edubot(preset)
    d = collect_diagram(damped, {**v, "k1": 1999.0}, "k1", 1999.0, 2000.0, [],
                        DiagramOptions(samples=1), searches=[symmetric_hop_search(damped, v,
                                                                                 "k1")])
    (rec,) = d.searches
    assert rec["status"] == "not_found" and not rec["success"] and fragment in rec["message"]
    assert "symmetric vertical hop" in rec["what"] and "families" not in rec


def test_a_search_outside_the_range_is_skipped_and_one_that_raises_is_failed(damped):
    from edubot_opt.core.errors import ModelError

    v = _edubot("edubot-paper")

    def boom(params):
        raise ModelError("no such orbit\n  here")

    searches = [PointSearch("far", 2500.0, boom), PointSearch("boom", 1999.5, boom),
                PointSearch("given", 2000.0, lambda p: PointOrbit(SearchStatus.NOT_FOUND,
                                                                  "none by design"))]
    d = collect_diagram(damped, {**v, "k1": 1999.0}, "k1", 1999.0, 2000.0, [],
                        DiagramOptions(samples=1), searches=searches)
    got = {r["name"]: (r["status"], r["message"]) for r in d.searches}
    assert got["far"][0] == "skipped" and "outside the range" in got["far"][1]
    assert got["boom"] == ("failed", "no such orbit here")
    assert got["given"] == ("not_found", "none by design")
    assert symmetric_hop_search(damped, v, "gamma") is None
