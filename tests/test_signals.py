"""SIGINT and SIGTERM: what each command saves and how it exits (issue 12, case 4).

The in-process tests check :mod:`edubot_opt.core.signals` itself (a real IPOPT
run that swallows the signal included); the others start ``edubot-opt`` in a
subprocess through :mod:`faults` and send the signal at a chosen moment: while
IPOPT runs, between points, during a save, during a simulation. Tiny problems
(the bouncing ball) keep them at a few seconds each; a hook pausing in the
corrector makes them last long enough to be hit.
"""

from __future__ import annotations

import io
import json
import os
import signal
import threading

import pytest
from faults import EXIT_FOR, FileAppears, HookCalled, run_cli

from edubot_opt.core import signals

CORRECT = "edubot_opt.continuation.step:Corrector.correct"
SAVE = "edubot_opt.io.persistence:save_branch"
#: a bouncing-ball branch: about 0.02 s a point, 1.5 s a run (0.05 s more a point with a pause)
BALL = ["continue", "--model", "bouncing_ball", "--param", "A", "--to", "0.8", "--max-points",
        "120"]


def _clean(err: str) -> None:
    assert "Traceback" not in err, err
    assert "KeyboardInterruptException" not in err, err


def _points(path) -> int:
    from edubot_opt.io.persistence import load_branch

    return len(load_branch(path).points)


@pytest.fixture
def handlers():
    """Install the CLI's handler in this process; restore pytest's afterwards."""
    old = {s: signal.getsignal(s) for s in signals.HANDLED}
    signals.clear()
    signals.install()
    yield
    signals.clear()
    for s, h in old.items():
        signal.signal(s, h)


# ------------------------------------------------------------------ the mechanism
def test_shielded_defers_the_signal_to_the_end_of_the_block(handlers):
    done = []
    with pytest.raises(signals.Interrupted) as info, signals.shielded():
        os.kill(os.getpid(), signal.SIGTERM)
        done.append("the save finished")  # not cut short by the signal
    assert done == ["the save finished"]
    assert info.value.exit_code == 143 and signals.pending() == signal.SIGTERM


def test_shielded_inside_a_handler_does_not_raise_again(handlers):
    with pytest.raises(signals.Interrupted):
        os.kill(os.getpid(), signal.SIGINT)
    with signals.shielded():  # the command saving what it computed
        os.kill(os.getpid(), signal.SIGINT)  # a second Ctrl-C during the save
    assert signals.pending() == signal.SIGINT


def test_converting_turns_a_mangled_interrupt_into_interrupted(handlers):
    with pytest.raises(signals.Interrupted) as info, signals.converting():
        with signals.shielded():
            os.kill(os.getpid(), signal.SIGTERM)
            # CasADi's "DM.__array__ returned a result with an exception set"
            raise SystemError("DM.__array__ returned a result with an exception set")
    assert info.value.exit_code == 143
    assert isinstance(info.value.__cause__, SystemError)


def test_after_the_command_signals_are_ignored(handlers):
    assert signals.settle()
    os.kill(os.getpid(), signal.SIGINT)  # no KeyboardInterrupt: the process is exiting
    assert signal.getsignal(signal.SIGTERM) is signal.SIG_IGN


def test_main_called_from_python_restores_the_handlers(capsys):
    from edubot_opt.cli.main import main

    before = signal.getsignal(signal.SIGINT)
    assert main(["--version"]) == 0
    assert signal.getsignal(signal.SIGINT) is before


def test_casadi_interrupt_warning_is_dropped_only_after_a_signal():
    pieces = ["CasADi - ", "2026", "-12-18 16:41:07", ' WARNING("', "KeyboardInterruptException",
              '") [', ".../casadi/interfaces/ipopt/ipopt_nlp.cpp:132", "]\n"]
    other = 'CasADi - 2026-12-18 WARNING("something else") [x.cpp:1]\n'
    for pending, expected in ((None, "".join(pieces)), (signal.SIGINT, "")):
        buf = io.StringIO()
        filt = signals._CasadiFilter(buf)
        signals._pending = pending
        try:
            filt.write("progress 1\n")
            for piece in pieces:
                filt.write(piece)
            filt.write(other)
            filt.write("Ca")  # held: it may start a CasADi line ...
            filt.write("tch\n")  # ... it did not
            filt.release()
        finally:
            signals.clear()
        assert buf.getvalue() == "progress 1\n" + expected + other + "Catch\n"


def test_an_ipopt_run_that_swallows_the_signal_ends_as_interrupted(handlers, capsys):
    """IPOPT catches the KeyboardInterrupt and returns; the recorded signal is raised."""
    import casadi as ca

    # deterministic: this problem takes IPOPT 3000 iterations (about 6 s) uninterrupted
    x = ca.MX.sym("x", 300)
    f = ca.sum1(ca.sin(x) ** 4 + (x - 3) ** 2 * ca.cos(x) ** 2)
    g = ca.vertcat(ca.sum1(x ** 2), ca.sum1(ca.sin(x)))
    solver = ca.nlpsol("slow", "ipopt", {"x": x, "f": f, "g": g}, {
        "print_time": False, "ipopt.print_level": 0, "ipopt.sb": "yes",
        "ipopt.max_iter": 3000, "ipopt.tol": 1e-30, "ipopt.acceptable_tol": 1e-30,
        "ipopt.acceptable_iter": 10000, "ipopt.hessian_approximation": "limited-memory"})
    timer = threading.Timer(0.3, os.kill, (os.getpid(), signal.SIGINT))
    timer.start()
    try:
        with pytest.raises(signals.Interrupted) as info, signals.quiet_casadi(), \
                signals.converting():
            solver(x0=1, lbg=[1, 0.1], ubg=[1, 0.1])
    finally:
        timer.cancel()
    assert info.value.exit_code == 130
    # IPOPT returned (it did not raise): the recorded signal was raised after it
    assert solver.stats()["return_status"] == "NonIpopt_Exception_Thrown"
    _clean(capsys.readouterr().err)


# ------------------------------------------------------------------ continue
@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_continue_saves_every_point_on_a_signal(tmp_path, sig):
    out = tmp_path / "b.json"
    r = run_cli([*BALL, "--out", str(out), "--checkpoint-every", "0"], HookCalled(0, 8), sig,
                hooks=[CORRECT + "@0.05"])
    assert r.marker_reached and r.code == EXIT_FOR[sig], r
    _clean(r.stderr)
    from edubot_opt.io.persistence import load_branch

    b = load_branch(out)
    assert b.status.value == "interrupted"
    assert ("SIGTERM" if sig == signal.SIGTERM else "SIGINT") in b.message
    # every accepted point: one per corrector call here (the ball's steps all succeed),
    # and the start point
    assert len(b.points) >= 7
    assert f"saved {len(b.points)} points" in r.stderr


def test_continue_interrupted_in_the_first_step_keeps_the_start_point(tmp_path):
    out = tmp_path / "b.json"
    r = run_cli([*BALL, "--out", str(out)], HookCalled(0, 1), signal.SIGINT,
                hooks=[CORRECT + "@0.3"], delay=0.1)
    assert r.marker_reached and r.code == 130, r
    assert _points(out) == 1


def test_continue_killed_loses_at_most_the_points_since_the_checkpoint(tmp_path):
    from edubot_opt.io.persistence import load_branch

    out = tmp_path / "b.json"
    r = run_cli([*BALL, "--out", str(out), "--checkpoint-every", "3"],
                FileAppears(out, lambda p: len(load_branch(p).points) >= 7), signal.SIGKILL,
                hooks=[CORRECT + "@0.05"])
    assert r.marker_reached and r.code == -signal.SIGKILL, r
    b = load_branch(out)  # a checkpoint loads as a branch, marked as one
    assert b.status.value == "running" and b.message.startswith("checkpoint")
    assert len(b.points) >= 7 and (len(b.points) - 1) % 3 == 0
    # the branch goes on from the checkpoint: the saved points are kept as they were
    n = len(b.points)
    r2 = run_cli([*BALL, "--out", str(out), "--resume", "--json"])
    assert r2.code == 0, r2
    doc = json.loads(r2.stdout)
    assert doc["status"] == "completed" and doc["points"][-1]["param"] == 0.8
    assert doc["start"]["message"] == f"resumed from {out} ({n} points)"
    again = load_branch(out)
    assert [p.param for p in again.points[:n]] == [p.param for p in b.points]


def test_continue_signal_during_a_save_still_writes_a_whole_file(tmp_path):
    """SIGINT while a checkpoint is written: the save completes, then the final one."""
    out = tmp_path / "b.json"
    r = run_cli([*BALL, "--out", str(out), "--checkpoint-every", "2"], HookCalled(0, 2),
                signal.SIGINT, hooks=[SAVE + "@0.3"], delay=0.1)
    assert r.marker_reached and r.code == 130, r
    _clean(r.stderr)
    from edubot_opt.io.persistence import load_branch

    b = load_branch(out)
    assert b.status.value == "interrupted" and len(b.points) >= 5
    assert r.calls == [3]  # two checkpoints and the final save
    assert not [p for p in os.listdir(tmp_path) if p.endswith(".tmp")]


@pytest.mark.slow  # 8 s; the fast set hits IPOPT in fixed-point --gait both
def test_continue_interrupted_while_ipopt_runs_edubot(tmp_path):
    """SIGINT inside an EduBot corrector solve (IPOPT) saves the branch, exit 130."""
    out = tmp_path / "b.json"
    r = run_cli(["continue", "--to", "1030", "--max-points", "40", "--out", str(out)],
                HookCalled(0, 4), signal.SIGINT, hooks=[CORRECT])
    assert r.marker_reached and r.code == 130, r
    _clean(r.stderr)
    assert _points(out) >= 3


@pytest.fixture
def mangled(monkeypatch, handlers):
    """The corrector's ``n``-th call receives SIGINT and raises CasADi's SystemError."""
    from edubot_opt.continuation.step import Corrector

    real = Corrector.correct
    calls = [0]

    def arm(n: int) -> None:
        def correct(self, *a, **k):
            calls[0] += 1
            if calls[0] == n:
                with signals.shielded():
                    os.kill(os.getpid(), signal.SIGINT)
                raise SystemError("<built-in method __array__ of DM object> returned a "
                                  "result with an exception set")
            return real(self, *a, **k)

        monkeypatch.setattr(Corrector, "correct", correct)

    return arm


def test_continue_saves_when_casadi_mangles_the_interrupt(tmp_path, capsys, mangled):
    from edubot_opt.cli.main import main
    from edubot_opt.io.persistence import load_branch

    mangled(6)
    out = tmp_path / "b.json"
    assert main([*BALL, "--out", str(out), "--checkpoint-every", "0"]) == 130
    b = load_branch(out)
    assert b.status.value == "interrupted" and len(b.points) == 6  # start + 5 steps
    _clean(capsys.readouterr().err)


def test_diagram_saves_when_casadi_mangles_the_interrupt(tmp_path, capsys, mangled):
    from edubot_opt.cli.main import main
    from edubot_opt.io.diagram_file import load_diagram

    mangled(25)
    out = tmp_path / "d.json"
    assert main(["diagram", "--model", "bouncing_ball", "--param", "A", "--from", "0.3",
                 "--to", "0.6", "--samples", "2", "--settle", "3", "--max-points", "60",
                 "--out", str(out)]) == 130
    d = load_diagram(out)
    assert d.status.value == "interrupted" and d.branches
    _clean(capsys.readouterr().err)


# ------------------------------------------------------------------ other commands
def test_fixed_point_both_gaits_interrupted_in_the_second_solve():
    # each solve pauses 0.5 s before it runs: the signal lands inside the second one (the
    # rest of the command takes ~0.3 s, so without the pause a loaded machine could finish
    # and print before the signal is delivered)
    r = run_cli(["fixed-point", "--gait", "both"], HookCalled(0, 2), signal.SIGINT,
                hooks=["edubot_opt.orbit.solve:GaitSolver.solve@0.5"])
    assert r.marker_reached and r.code == 130, r
    _clean(r.stderr)
    assert r.stdout == ""  # no summary of half the request


@pytest.mark.slow  # a guard: this already worked before issue 12
def test_simulate_terminated_during_the_simulation():
    r = run_cli(["simulate", "-n", "5000"], HookCalled(0, 1), signal.SIGTERM, delay=0.5,
                hooks=["edubot_opt.sim.simulate:simulate"])
    assert r.marker_reached and r.code == 143, r
    _clean(r.stderr)
    assert r.stderr.strip().splitlines()[-1] == "edubot-opt: terminated"


@pytest.mark.slow  # a guard: this already worked before issue 12
def test_diagram_saves_on_sigterm(tmp_path):
    from edubot_opt.io.diagram_file import load_diagram

    out = tmp_path / "d.json"
    r = run_cli(["diagram", "--model", "bouncing_ball", "--param", "A", "--from", "0.3",
                 "--to", "0.6", "--samples", "2", "--settle", "3", "--max-points", "60",
                 "--out", str(out)], HookCalled(0, 30), signal.SIGTERM,
                hooks=[CORRECT + "@0.03"])
    assert r.marker_reached and r.code == 143, r
    _clean(r.stderr)
    d = load_diagram(out)
    assert d.status.value == "interrupted" and d.branches


# ------------------------------------------------------------------ several moments (slow)
@pytest.mark.slow
@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
@pytest.mark.parametrize("calls", [1, 3, 9])
def test_continue_edubot_at_several_moments(tmp_path, sig, calls):
    out = tmp_path / "b.json"
    r = run_cli(["continue", "--to", "1030", "--max-points", "40", "--out", str(out),
                 "--checkpoint-every", "2"], HookCalled(0, calls), sig, hooks=[CORRECT])
    assert r.marker_reached and r.code == EXIT_FOR[sig], r
    _clean(r.stderr)
    from edubot_opt.io.persistence import load_branch

    b = load_branch(out)
    assert b.status.value == "interrupted" and len(b.points) >= calls


@pytest.mark.slow
@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
@pytest.mark.parametrize("calls", [1, 2])
def test_fixed_point_both_at_several_moments(sig, calls):
    r = run_cli(["fixed-point", "--gait", "both"], HookCalled(0, calls), sig, delay=0.05,
                hooks=["edubot_opt.orbit.solve:GaitSolver.solve"])
    assert r.marker_reached and r.code == EXIT_FOR[sig], r
    _clean(r.stderr)


@pytest.mark.slow
@pytest.mark.parametrize("argv, hook, calls", [
    (["control"], "edubot_opt.sim.returnmap:ReturnMap.evaluate", 20),
    (["control", "--model", "conservative"], "edubot_opt.orbit.solve:GaitSolver.solve", 1),
    (["optimize", "--free", "k1"], "edubot_opt.study.design:optimize_design", 1),
    (["figures", "--quick", "--out", "{tmp}/figs"], "edubot_opt.paper.figures:make_figures", 1),
])
def test_every_command_exits_130_or_143(tmp_path, argv, hook, calls):
    argv = [a.format(tmp=tmp_path) for a in argv]
    for sig in (signal.SIGINT, signal.SIGTERM):
        r = run_cli(argv, HookCalled(0, calls), sig, delay=0.5, hooks=[hook], timeout=120)
        assert r.marker_reached and r.code == EXIT_FOR[sig], r
        _clean(r.stderr)


@pytest.mark.slow
def test_continue_repeated_ctrl_c_still_saves(tmp_path):
    out = tmp_path / "b.json"
    r = run_cli([*BALL, "--out", str(out)], HookCalled(0, 6), signal.SIGINT,
                hooks=[CORRECT + "@0.05", SAVE + "@0.2"], repeat=4, repeat_delay=0.1)
    assert r.code == 130, r
    assert _points(out) >= 6


def test_harness_reports_a_run_that_ends_before_the_marker():
    r = run_cli(["--version"], HookCalled(0, 1), signal.SIGINT,
                hooks=["edubot_opt.orbit.solve:GaitSolver.solve"], timeout=30)
    assert not r.marker_reached and r.code == 0 and r.calls == [0]
