"""Command line: `vsplan plan PROBLEM -o PLAN.json` (and `--example fig1`; `-o -` writes the plan
to standard output and the summary to standard error), `vsplan verify PLAN.json`,
`vsplan simulate SCENARIO -o DIR` and `vsplan batch [CONFIG] -o DIR`.

Exit codes (the constants below): plan: 0 certified, 1 not certified (infeasible); verify: 0 the
certificate holds, 1 it does not; simulate: 0 success, 1 the run did not meet its success
criteria; batch: 0 every run recorded (failed runs are results); all: 2 error (bad input or
solver failure).
Errors are one line on stderr; set VSPLAN_DEBUG=1 for a traceback of unexpected failures.
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

from vsplan.errors import VsplanError
from vsplan.examples import SHIPPED_EXAMPLES, example_path
from vsplan.fileformat import check_output_file, check_output_folder, integer, one_line, write_bytes

#: Exit codes of every command (module docstring; docs/formats.md).
EXIT_CERTIFIED = 0
EXIT_NOT_CERTIFIED = 1
EXIT_ERROR = 2
EXIT_AMBIGUOUS = 3
EXIT_INTERRUPTED = 130
#: `-o -`: the plan goes to standard output.
STDOUT = "-"


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> None:  # one line, exit code 2
        self.exit(EXIT_ERROR, f"vsplan: error: {message}\n")


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="vsplan", description="Certified trajectory planning for visual servoing.")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)
    p = sub.add_parser("plan", help="plan a certified camera trajectory from a problem file")
    source = p.add_mutually_exclusive_group(required=True)
    source.add_argument("problem", nargs="?", help="problem file (YAML or JSON)")
    source.add_argument("--example", choices=SHIPPED_EXAMPLES, help="use a built-in problem (paper §4)")
    p.add_argument("-o", "--output", required=True, help="plan file to write (JSON); '-' for standard output")
    p.add_argument("--figure", help="also write the 3D and image-plane figure (PNG, PDF, SVG)")
    p.add_argument("--degree", type=int, help="override planner.translation_degree")
    p.add_argument("--solver", help="override planner.solver (clarabel, scs, csdp, mosek)")
    p.add_argument("--objective", help="override planner.objective (shortest, feasibility)")
    p.add_argument("-q", "--quiet", action="store_true", help="print nothing but errors")
    v = sub.add_parser("verify", help="re-run the independent verification of a plan file from the file alone")
    v.add_argument("plan", help="plan file (JSON) written by `vsplan plan`")
    v.add_argument("-q", "--quiet", action="store_true", help="print nothing but errors")
    s = sub.add_parser("simulate", help="teach, plan and servo in the Drake simulation (docs/simulation.md)")
    s.add_argument("scenario", help="scenario file (YAML) or the name of a shipped scenario (e.g. fig2)")
    s.add_argument("-o", "--output", required=True, help="output folder (summary.json, log.npz, ...)")
    s.add_argument("--run-uncertified", action="store_true", help="track the plan even if it is not certified")
    s.add_argument("-q", "--quiet", action="store_true", help="print nothing but errors")
    b = sub.add_parser("batch", help="Monte-Carlo runs of plan + closed loop on Dask (docs/batch.md)")
    b.add_argument("config", nargs="?", default="tiny",
                   help="batch config (YAML) or the name of a shipped one (default: tiny)")
    b.add_argument("-o", "--output", required=True, help="output folder; an interrupted batch resumes there")
    b.add_argument("--runs", type=int, help="override the config's number of runs")
    b.add_argument("--workers", type=int, help="LocalCluster workers (default: one per core; 0: no Dask)")
    b.add_argument("--scheduler", help="address of an existing Dask scheduler instead of a LocalCluster")
    b.add_argument("-q", "--quiet", action="store_true", help="no progress bar, print nothing but errors")
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        if args.command == "plan":
            return _plan_command(args)
        if args.command == "verify":
            return _verify_command(args)
        if args.command == "simulate":
            return _simulate_command(args)
        if args.command == "batch":
            return _batch_command(args)
    except VsplanError as exc:
        print(f"vsplan: error: {one_line(exc, 1000)}", file=sys.stderr)
        return EXIT_ERROR
    except KeyboardInterrupt:
        print("vsplan: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED
    except BrokenPipeError:  # the reader of stdout went away (`| head`): stop quietly, as the docs advise
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return EXIT_ERROR
    except SystemExit as exc:  # Drake's DRAKE_DEMAND ends as SystemExit: a solver failure, not an exit
        print(f"vsplan: error: solver failure: {one_line(exc.code)}", file=sys.stderr)
        return EXIT_ERROR
    except Exception as exc:  # a bug: still one line unless debugging
        if os.environ.get("VSPLAN_DEBUG"):
            raise
        print(f"vsplan: internal error: {type(exc).__name__}: {one_line(exc)}", file=sys.stderr)
        return EXIT_ERROR
    return EXIT_ERROR


def _plan_command(args: argparse.Namespace) -> int:
    """Validate every input and output path first, plan, then write the plan and the figure."""
    from vsplan.planner import plan
    from vsplan.problem import load_problem, with_planner

    source = example_path(args.example) if args.example else Path(args.problem)
    problem = load_problem(source)
    overrides = {k: v for k, v in (("translation_degree", args.degree), ("solver", args.solver and args.solver.lower()),
                                   ("objective", args.objective and args.objective.lower())) if v is not None}
    if overrides:
        problem = with_planner(problem, **overrides)
    to_stdout = args.output == STDOUT
    output = None if to_stdout else check_output_file(args.output, inputs=[source])
    figure = _figure_path(Path(args.figure), inputs=[source, output]) if args.figure else None
    try:
        result = plan(problem)
    except VsplanError as exc:  # e.g. a degenerate estimate: name the problem file as the loaders do
        raise VsplanError(f"{source}: {exc}") from None
    image = _render_figure(result, problem, figure) if figure else None
    if to_stdout:
        sys.stdout.write(result.to_json())
        sys.stdout.flush()
    else:
        result.save(output, inputs=[source])
    if figure:
        write_bytes(figure, image, inputs=[source, output])
    if not args.quiet:
        print(summary(result, problem, "standard output" if to_stdout else output, args.figure),
              file=sys.stderr if to_stdout else sys.stdout)
    return {"certified": EXIT_CERTIFIED, "infeasible": EXIT_NOT_CERTIFIED,
            "ambiguous": EXIT_AMBIGUOUS}.get(result.status, EXIT_ERROR)


def _verify_command(args: argparse.Namespace) -> int:
    """Re-run the verification of a plan file; 0 only if its certificate holds."""
    from vsplan.plan_verification import audit_plan_file

    audit = audit_plan_file(args.plan)
    if not args.quiet:
        print(verify_summary(audit, args.plan))
    return EXIT_CERTIFIED if audit.holds else EXIT_NOT_CERTIFIED


def verify_summary(audit, path: str) -> str:
    """The report printed by `vsplan verify`: the plan, its digest, the re-run margins, the verdict."""
    plan, v = audit.plan, audit.verification
    unit = "m" if plan.units == "m" else "normalized units"
    digest = {"match": "matches the content", "absent": "none (edits cannot be detected)",
              "mismatch": "DOES NOT MATCH: the file was edited after it was written"}[audit.digest]
    lines = [f"plan         {path}: status {plan.status}, {len(plan.points_D)} points, translation degree "
             f"{plan.translation_degree}",
             f"digest       {digest}",
             f"verification {len(v.checks) - len(v.failures())} of {len(v.checks)} checks pass, re-run from the file"]
    lines += margin_lines(v.margins(), [c.to_dict() for c in v.checks], unit)
    lines += [f"  {d}" for d in audit.disagreements]
    reasons = audit.reasons()
    lines.append("certificate  HOLDS" if not reasons else f"certificate  DOES NOT HOLD: {'; '.join(reasons)}")
    return "\n".join(lines)


def _figure_path(path: Path, inputs: list[Path]) -> Path:
    """The figure file, checked before planning: a writable plain file with a known image extension."""
    from matplotlib.backend_bases import FigureCanvasBase

    kinds = FigureCanvasBase.get_supported_filetypes()
    if path.suffix.lower().lstrip(".") not in kinds:
        raise VsplanError(f"figure '{path}' must end in one of {', '.join('.' + k for k in sorted(kinds))}")
    return check_output_file(path, inputs)


def _simulate_command(args: argparse.Namespace) -> int:
    from vsplan.sim.simulation import format_summary, simulate

    check_output_folder(args.output)
    summary = simulate(args.scenario, args.output, run_uncertified=args.run_uncertified)
    if not args.quiet:
        print(format_summary(summary, args.output))
    return EXIT_CERTIFIED if summary["success"] else EXIT_NOT_CERTIFIED


def _batch_command(args: argparse.Namespace) -> int:
    from vsplan.batch import load_config, run_batch, with_runs
    from vsplan.batch.config import MAX_RUNS
    from vsplan.batch.report import format_summary

    config = load_config(args.config)
    if args.runs is not None:
        config = with_runs(config, integer(args.runs, "--runs", 1, MAX_RUNS))
    if args.workers is not None and args.workers < 0:
        raise VsplanError(f"--workers must be >= 0 (got {args.workers})")
    result = run_batch(config, args.output, scheduler=args.scheduler, workers=args.workers,
                       progress=not args.quiet)
    if not args.quiet:
        print(format_summary(result.summary, result.out_dir, result.ran, result.wall_s, result.workers))
    return EXIT_CERTIFIED


def _render_figure(result, problem, path: Path) -> bytes:
    """The plan figure (3D path and image plane) encoded in the format of `path`'s extension."""
    import io

    from vsplan.plots.plan import plot_plan

    fig = plot_plan(result, problem)
    buffer = io.BytesIO()
    try:
        fig.savefig(buffer, format=path.suffix.lower().lstrip("."), dpi=120)
    except (ValueError, OSError) as exc:
        raise VsplanError(f"cannot draw figure '{path}': {one_line(exc)}") from None
    return buffer.getvalue()


def summary(result, problem, output: Path, figure: str | None) -> str:
    """The certificate summary printed by `vsplan plan`."""
    m, t = result.margins, result.timings_ms
    unit = "m" if result.units == "m" else "normalized units"
    lines = [
        f"problem      {problem.name}: {problem.n_points} points, translation degree "
        f"{result.translation_degree}, solver {problem.planner.solver}",
        f"estimation   {result.estimation['method']}: {result.estimation['reason']}",
        f"             reprojection {result.estimation['reprojection_rms_px']:.3f} px RMS, units: {unit}",
    ]
    lines += [f"note         {a}" for a in result.estimation.get("assumptions", [])]
    lines += uncertainty_lines(result.estimation.get("uncertainty"), problem.planner.uncertainty)
    lines.append(f"status       {result.status.upper()}: {result.reason}")
    lines += margin_lines(m, result.checks, unit)
    lines.append("timings ms   " + ", ".join(f"{k} {v:.1f}" for k, v in t.items()))
    lines.append(f"wrote        {output}" + (f", {figure}" if figure else ""))
    return "\n".join(lines)


def uncertainty_lines(u: dict | None, mode: str) -> list[str]:
    """The estimate's 99 % uncertainty and how the certificate used it (nothing when the data
    are noise-free)."""
    from vsplan.robust import NEGLIGIBLE_PX, NEGLIGIBLE_RANGE

    if not u or (u["scale_range"][1] / u["scale_range"][0] - 1 < NEGLIGIBLE_RANGE and u["image_px"] < NEGLIGIBLE_PX):
        return []
    lo, hi = u["scale_range"]
    use = ("not used: planner.uncertainty is nominal" if mode == "nominal" else
           "metric margins certified at both scales, image margin widened mid-path"
           + (", path deviation checked along the path" if mode == "robust" else
              ", path allowance in the clearance"))
    return [f"uncertainty  99 %: scale x[{lo:.3f}, {hi:.3f}], rotation {u['rotation_deg']:.2f} deg, "
            f"direction {u['direction_deg']:.2f} deg, image {u['image_px']:.2f} px"
            + (f", path {u['path_allowance']:.4g}" if u.get("path_allowance") else "") + f" ({use})"]


def margin_lines(margins: dict, checks: list[dict], unit: str) -> list[str]:
    """The smallest margin of each kind and the first failed check, as `vsplan plan` prints them."""
    lines = []
    for key, label, u in (("min_image_margin_px", "image margin", "px"), ("min_depth", "depth", unit),
                          ("min_workspace_slack", "workspace", unit),
                          ("min_obstacle_clearance", "obstacle gap", unit),
                          ("min_sight_line_clearance", "sight lines", unit),
                          ("min_viewing_margin_deg", "viewing angle", "deg"),
                          ("min_path_obstacle_clearance", "real gap", unit),
                          ("min_path_sight_line_clearance", "real sight", unit),
                          ("min_path_workspace_slack", "real workspace", unit),
                          ("min_path_depth", "real depth", unit),
                          ("min_path_viewing_margin_deg", "real viewing", "deg")):
        if key in margins:
            lines.append(f"  {label:<15}{margins[key]:>10.4g} {u:<5} at a = {margins[key + '_at']:.3f}  "
                         f"({margins[key + '_constraint']})")
    failed = [c for c in checks if not c["passed"]]
    if failed:
        lines.append(f"  {len(failed)} check(s) fail, first: {failed[0]['name']} = {failed[0]['min']:.4g} "
                     f"< {failed[0]['required']:g} at a = {failed[0]['at']:.3f}")
    return lines


if __name__ == "__main__":
    sys.exit(main())
