"""``edubot-opt diagram``: every gait family over a parameter range, in one file.

The generic collection is :func:`edubot_opt.study.diagram.collect_diagram`;
this module wires the seed providers of a registered model:

* ``named``: the model's named gaits (its gait finder) at the start of the range;
* ``settle``: a grid of section states at ``--samples`` values along the range
  (``--to`` always among them), each simulated for ``--settle`` returns; states
  that settle onto an orbit of period one to eight half-strides are solved as
  gaits (period ``n >= 3`` by :func:`edubot_opt.orbit.periodic.solve_period_n`);
* the providers registered with :func:`register_seed_provider` (the hook for
  searches living elsewhere).

EduBot models are also searched for the symmetric vertical hop at ``k1 = k2``
(:func:`edubot_opt.paper.analysis.symmetric_hop_search`): it exists at that
value only, so it is recorded in the file's ``searches`` (found, with the
families it meets, or the evidence why none exists), not as a family.
"""

from __future__ import annotations

import argparse
import itertools
import os
import sys
import time
from collections.abc import Callable

import numpy as np

from edubot_opt.cli.common import (
    EXIT_FAILED,
    EXIT_OK,
    EXIT_STOPPED,
    EXIT_USAGE,
    KIND_EMPTY,
    ModelSetup,
    add_common_options,
    add_mkdir_option,
    check_output,
    check_plot_stem,
    error_line,
    finite_float,
    model_from_args,
    model_json,
    params_lines,
    positive_int,
    print_json,
    units_json,
)
from edubot_opt.cli.fixed_point import UNITS, gait_names, solve_named_gait
from edubot_opt.core import signals
from edubot_opt.core.errors import (
    EdubotOptError,
    GaitNotFoundError,
    ModelError,
    NoReturnError,
    ParameterError,
)
from edubot_opt.core.jsonio import to_jsonable

__all__ = ["add_parser", "cmd_diagram", "register_seed_provider", "named_provider",
           "settle_provider", "EXIT_CODES_TEXT"]

EXIT_CODES_TEXT = """\
exit codes:
  0  every family found was followed to a regular end (the range, a sequence
     change that ends it, a family already found, --max-points)
  2  usage error: bad option, parameter name, range or --out file (one line on stderr)
  3  no gait was found over the range
  4  some branch stalled or is not resolved (numerical; see its message)
  130  interrupted (Ctrl-C, SIGINT): what was computed is saved in --out (re-run to
       resume); --out is rewritten after every half of a family and every seed
       value, so a run that is killed loses at most the half being continued
  143  terminated (SIGTERM): as for 130"""

#: factories ``factory(setup, lo, hi) -> SeedProvider | None`` called for every diagram
_EXTRA_PROVIDERS: list[Callable] = []



def register_seed_provider(factory: Callable) -> Callable:
    """Add ``factory(setup, lo, hi) -> SeedProvider | None`` to every ``diagram`` run.

    The hook for seeds found by other searches (e.g. the symmetric hop at
    ``k1 = k2``); returns ``factory`` so it can decorate.
    """
    _EXTRA_PROVIDERS.append(factory)
    return factory


def named_provider(setup: ModelSetup, lo: float):
    """The model's named gaits, solved by its gait finder at the start ``lo`` of the range."""
    from edubot_opt.study.diagram import SeedProvider

    entry = setup.entry

    def seeds(params):
        out = []
        sub = setup._replace(params=params)
        for gait in gait_names(setup):
            try:
                out.append(solve_named_gait(sub, gait, entry.gaits[gait].energy_at(params)))
            except (GaitNotFoundError, ModelError, NoReturnError):
                continue
        return out

    return SeedProvider("named", seeds, values=(float(lo),))


def _grid(setup: ModelSetup, params) -> list[np.ndarray]:
    """Start states of the settling grid."""
    chart = setup.system.require_section().chart_names
    if setup.is_edubot:
        from edubot_opt_problems.edubot import SETTLE_GRID

        return [np.array(q) for q in itertools.product(*(SETTLE_GRID[c] for c in chart))]
    q0 = setup.entry.start_state(params)
    if q0 is None:
        return []
    axes = [(q - max(abs(q), 0.1) / 2, q, q + max(abs(q), 0.1) / 2) for q in q0]
    return [np.array(q) for q in itertools.product(*axes)]


def point_searches(setup: ModelSetup, param: str) -> list:
    """Searches at one value: EduBot's symmetric hop at ``k1 = k2`` (none for other models)."""
    if not setup.is_edubot:
        return []
    from edubot_opt.paper.analysis import symmetric_hop_search

    hop = symmetric_hop_search(setup.system, setup.params, param)
    return [hop] if hop is not None else []


def settle_provider(setup: ModelSetup, settle: int):
    """Gaits the grid of start states settles onto (period one to eight) at given parameters."""
    from edubot_opt.study.diagram import settling_provider

    energy_of = next(iter(setup.entry.gaits.values()), None)

    def grid_energy(params):
        return energy_of.energy_at(params) if energy_of is not None else None

    return settling_provider(setup.system, lambda params: _grid(setup, params), settle,
                             grid_energy)


def add_parser(sub) -> None:
    """Register ``edubot-opt diagram`` on the subparsers object ``sub``."""
    dp = sub.add_parser(
        "diagram",
        help="every gait family over a parameter range (one file with every branch)",
        description="Collect every gait family over --param in [--from, --to]: the named\n"
        "gaits at --from, the gaits a grid of start states settles onto at --samples\n"
        "values along the range (--to among them; periods of one to eight\n"
        "half-strides), and the period-two branches born at every period\n"
        "doubling. Each family is continued both ways from its seed through every\n"
        "sequence change until it leaves the range, ends, or runs onto a family already\n"
        "found; seeds of an orbit already found (touchdowns z or S z equal at the same\n"
        "parameter value) are merged into it. Prints each family (word, period in\n"
        "half-strides, stability segments, special points, ends); --out writes all of\n"
        "it, and re-running with the same --out resumes (finished families are kept).\n"
        "EduBot: the symmetric vertical hop is searched at k1 = k2 and recorded, found\n"
        "or with why none exists.\n"
        "Angles (th) are in rad.",
        epilog=EXIT_CODES_TEXT,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    dp.add_argument("--param", default=None, metavar="NAME",
                    help="parameter to vary (EduBot default k1): a model parameter")
    dp.add_argument("--from", dest="lo", type=finite_float, required=True, metavar="VALUE",
                    help="start of the range")
    dp.add_argument("--to", dest="hi", type=finite_float, required=True, metavar="VALUE",
                    help="end of the range (above --from)")
    dp.add_argument("--samples", type=positive_int, default=3, metavar="N",
                    help="parameter values (ends included; --to for 1) at which the start "
                    "grid is settled (default 3)")
    dp.add_argument("--settle", type=positive_int, default=40, metavar="N",
                    help="returns simulated from each start state before testing whether it "
                    "settled (default 40)")
    dp.add_argument("--max-points", type=positive_int, default=400, metavar="N",
                    help="largest number of points of each half of a family (default 400)")
    dp.add_argument("--max-branches", type=positive_int, default=20, metavar="N",
                    help="largest number of families (default 20)")
    dp.add_argument("--no-switch", action="store_true",
                    help="do not switch to period-two branches at period doublings")
    dp.add_argument("--out", default=None, metavar="FILE",
                    help="write the diagram (every branch, all points) to FILE (JSON); an "
                    "existing FILE of the same study is resumed")
    dp.add_argument("--plot", default=None, metavar="PREFIX",
                    help="write PREFIX_diagram and (when recorded) PREFIX_max_roll as PNG and "
                    "PDF")
    dp.add_argument("--coordinate", default=None, metavar="STATE",
                    help="touchdown state plotted by --plot (default: th for EduBot, else "
                    "the last state)")
    add_mkdir_option(dp)
    add_common_options(dp)
    dp.set_defaults(handler=cmd_diagram)


def _param(setup: ModelSetup, name: str | None) -> str:
    names = setup.system.parameter_names
    if name is None:
        if "k1" in names:
            return "k1"
        raise ParameterError(f"--param is required for the {setup.entry.name} model; its "
                             f"parameters: {', '.join(names)}")
    if name not in names:
        raise ParameterError(f"--param {name!r} is not a parameter of the {setup.system.name} "
                             f"model; valid names: {', '.join(names)}")
    return name


def _load_previous(path: str, setup: ModelSetup, param: str, lo: float, hi: float):
    from edubot_opt.io.diagram_file import load_diagram

    if not os.path.exists(path):
        return None
    d = load_diagram(path)  # PersistenceError: exit 2 with the file and the reason
    if d.model != setup.system.name or d.param != param or (d.lo, d.hi) != (lo, hi):
        raise ParameterError(f"--out {path!r} holds a diagram of {d.model} over {d.param} in "
                             f"[{d.lo:g}, {d.hi:g}], not {setup.system.name} over {param} in "
                             f"[{lo:g}, {hi:g}]; give another --out to start a new one")
    if any(abs(d.params[k] - v) > 0 for k, v in setup.params.items()
           if k != param and k in d.params):
        raise ParameterError(f"--out {path!r} was computed with other parameter values; "
                             "give another --out to start a new one")
    return d


def _print(setup: ModelSetup, d, saved: str | None, figures: list[str]) -> None:
    for line in params_lines(setup):
        print(line)
    print(f"diagram {d.param} in [{d.lo:g}, {d.hi:g}]: {len(d.branches)} branches, "
          f"{len(d.seeds)} seeds ({sum(s['outcome'] == 'duplicate' for s in d.seeds)} merged)")
    for fam in d.branches:
        pts = fam.points
        lo = min(p.param for p in pts) if pts else float("nan")
        hi = max(p.param for p in pts) if pts else float("nan")
        print(f"branch {fam.id}  period {fam.period}  {fam.origin}; {len(pts)} points, "
              f"{d.param} {lo:.6g} .. {hi:.6g}")
        for w in fam.words:
            print(f"  word      {' '.join(w)}")
        seg = ", ".join(f"{'stable' if s['stable'] else 'unstable'} {s['from']:.6g}.."
                        f"{s['to']:.6g}" for s in fam.stability)
        print(f"  stability {seg}")
        for sp in fam.special_points:
            if sp.type in ("end", "stability_change"):
                continue
            print(f"  {sp.type:<17} {d.param} = {sp.param:.10g}")
        for j in fam.jumps():
            print(f"  jump      at {d.param} = {j['param']:.10g} the touchdown state jumps by "
                  f"{j['distance']:.3g} into {' '.join(j['new_sequence'])} (another orbit)")
        for direction, h in fam.halves.items():
            print(f"  end {direction:<5} {h.status}: {h.message}")
        if fam.merged:
            print(f"  merged    {len(fam.merged)} seeds (largest distance "
                  f"{max(m['distance'] for m in fam.merged):.2g})")
    for rec in d.searches:
        print(f"search  {rec['name']} at {d.param} = {rec['param']:.10g}: {rec['status']}: "
              f"{rec['message']}")
        for m in rec.get("families", []):
            how = "meets" if m["meets"] else "nearest point of"
            print(f"  {how} branch {m['branch']} (touchdowns {m['distance']:.3g} apart)")
    print(f"status  {d.status}: {d.message} ({d.elapsed:.1f} s)")
    if saved:
        print(f"saved   {saved}")
    if figures:
        print(f"figures {' '.join(figures)}")


def cmd_diagram(args: argparse.Namespace) -> int:
    """``edubot-opt diagram``: collect, continue and merge every gait family over a range."""
    from edubot_opt.continuation import ContinuationOptions
    from edubot_opt.io.diagram_file import diagram_summary, save_diagram
    from edubot_opt.io.persistence import resume_branch
    from edubot_opt.study.diagram import DiagramOptions, DiagramStatus, collect_diagram

    setup = model_from_args(args)
    param = _param(setup, args.param)
    spec = setup.system.parameter(param)
    lo, hi = spec.validate(args.lo), spec.validate(args.hi)  # ParameterError: exit 2
    if not lo < hi:
        raise ParameterError(f"--from {args.lo:g} must be below --to {args.hi:g}")
    if not gait_names(setup) and setup.entry.start is None:
        raise ParameterError(f"the {setup.entry.name} model has no named gaits or start state "
                             "to seed a diagram from")
    options = DiagramOptions(samples=args.samples, switch=not args.no_switch,
                             max_branches=args.max_branches,
                             continuation=ContinuationOptions(max_points=max(args.max_points,
                                                                             2)))
    if args.out is not None:
        check_output(args.out, "--out", create=args.mkdir,
                     kinds=(KIND_EMPTY, "json:edubot_opt.diagram"), what="diagram file")
    if args.plot is not None:
        check_plot_stem(args.plot, ("diagram", "max_roll"), create=args.mkdir)
    previous = None  # an empty --out (made by the user) starts a new diagram
    if args.out is not None and os.path.exists(args.out) and os.path.getsize(args.out):
        previous = _load_previous(args.out, setup, param, lo, hi)
    base = {**setup.params, param: lo}
    providers = [named_provider(setup, lo), settle_provider(setup, args.settle)]
    for factory in _EXTRA_PROVIDERS:
        prov = factory(setup, lo, hi)
        if prov is not None:
            providers.append(prov)

    bar = None
    if not args.json and sys.stderr.isatty():
        from tqdm import tqdm

        bar = tqdm(total=None, file=sys.stderr, leave=False, bar_format="{desc} [{elapsed}]")

    def progress(text: str) -> None:
        if bar is not None:
            bar.set_description_str(text, refresh=True)

    seen: dict = {}

    def save(d) -> None:
        seen["diagram"] = d
        if args.out is not None:
            with signals.shielded():  # a signal waits until the file is written
                save_diagram(d, args.out, setup.system)

    def resume(branch, to, opt, on_point):
        return resume_branch(branch, to=to, options=opt, on_point=on_point)

    t0 = time.perf_counter()
    try:
        with signals.converting():  # a CasADi-mangled interrupt is an interrupt
            d = collect_diagram(setup.system, base, param, lo, hi, providers, options,
                                searches=point_searches(setup, param), previous=previous,
                                resume=resume, progress=progress, on_change=save)
    except KeyboardInterrupt:
        # collect_diagram saves on an interrupt it sees; one that reached it as another
        # exception (converted above) has not been saved yet
        d = seen.get("diagram")
        if d is not None and d.status is not DiagramStatus.INTERRUPTED:
            d.status, d.message = DiagramStatus.INTERRUPTED, "interrupted by the user"
            save(d)
        raise
    finally:
        if bar is not None:
            bar.close()
    problems: list[str] = []
    saved = None
    if args.out is not None:
        try:
            save(d)
            saved = args.out
        except (OSError, EdubotOptError) as exc:
            problems.append(f"cannot write --out {args.out}: {exc}")
    figures: list[str] = []
    if args.plot and d.branches:
        from edubot_opt.viz.branch import save_figure
        from edubot_opt.viz.diagram import plot_diagram, plot_diagram_max_roll

        try:
            fig = plot_diagram(d, args.coordinate, system=setup.system)
            figures += [str(p) for p in save_figure(fig, f"{args.plot}_diagram")]
            if any("max_abs_th" in p.measures for f in d.branches for p in f.points):
                fig = plot_diagram_max_roll(d, system=setup.system)
                figures += [str(p) for p in save_figure(fig, f"{args.plot}_max_roll")]
        except ValueError as exc:
            problems.append(f"--plot: {exc}")
        except OSError as exc:
            problems.append(f"cannot write --plot figures {args.plot}_*: {exc}")
    if args.json:
        out = diagram_summary(d, setup.system)
        out.update({"model": {**model_json(setup), **out["model"]},
                    "overrides": setup.overrides, "saved": saved, "figures": figures,
                    "wall_time": time.perf_counter() - t0})
        units = units_json(setup.system, {**UNITS, "param": spec.unit, "elapsed": "s",
                                          "wall_time": "s", "max_abs_th": "rad",
                                          "half_strides": ""})
        print_json("diagram", to_jsonable(out), units)
    else:
        _print(setup, d, saved, figures)
    for problem in problems:
        error_line(problem)
    if problems:
        return EXIT_USAGE
    if d.status is DiagramStatus.NO_GAIT:
        return EXIT_STOPPED
    if d.status is DiagramStatus.INCOMPLETE:
        return EXIT_FAILED
    return EXIT_OK
