"""The Section VI study: what of the paper's simulation section reproduces, and what does not.

Run from the repository root (about ten seconds; ``--quick`` takes a few and is run by the tests)::

    python studies/paper_section6/run.py            # writes reports/paper_section6/
    python studies/paper_section6/run.py --quick --out /tmp/section6

It regenerates Figure 1 (nominal and perturbed), Table I under the model as stated (mu in
{0.1, ..., 0.9}, kappa in {-2, ..., 0.5}, every theta = 0.5, A_hat = B_hat = H_hat = mu J) under each
sampling semantics, the closest other reading (A_hat = mu I), the constants, hypothesis and verdict
tables, the best certified pre-feedback design, and ``README.md`` with the paper's numbers beside ours.
Every number in the README is computed by this run; ``results.json`` holds them all.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import sys
import time
from pathlib import Path
from typing import Any

if "OPENBLAS_NUM_THREADS" not in os.environ:  # one BLAS thread: see studies/benchmarks/common.py
    os.environ["OPENBLAS_NUM_THREADS"] = "1"
    os.execv(sys.executable, [sys.executable, *sys.argv])

import numpy as np  # noqa: E402
from scipy.optimize import curve_fit  # noqa: E402

from hfo_analysis.cli.common import jsonable  # noqa: E402
from hfo_analysis.margins import directional_margin  # noqa: E402
from hfo_analysis.model import Sampling  # noqa: E402
from hfo_analysis.problem import FOProblem, load_problem  # noqa: E402
from hfo_analysis.report import (  # noqa: E402
    check_table,
    constants_table,
    design_table,
    plot_error,
    plot_tradeoff,
    sweep_table,
    verdict_table,
)
from hfo_analysis.report.analysis import ProblemAnalysis, ReportOptions, SimulationSummary, analyse_problem  # noqa: E402
from hfo_analysis.simulate import simulate  # noqa: E402
from hfo_analysis.sweep import run_sweep  # noqa: E402

ROOT = Path(__file__).resolve().parents[2]
NOMINAL = ROOT / "problems" / "paper_section6.toml"
PERTURBED = ROOT / "problems" / "paper_section6_perturbed.toml"
SAMPLINGS = (Sampling.PRE_JUMP, Sampling.POST_JUMP, Sampling.MEASURED)
#: The A_hat = mu I variant of the perturbed problem, written beside the README so its command runs.
IDENTITY_FILE = "paper_section6_perturbed_identity.toml"
#: The file (beside the README, ignored by git) that gets the run time, so a run rewrites no tracked file just for it.
TIMING = "timing.txt"

#: Relative spread over kappa below which an error counts as independent of kappa.
KAPPA_RTOL = 0.01

#: The paper's numbers (Section VI, Figure 1 caption and Table I).
PAPER = {
    "nominal_error": 3.26e-15,
    "table1_mu": (0.1, 0.3, 0.5, 0.7, 0.9),
    "table1_kappa": (-2.0, -1.5, -1.0, -0.5, 0.5),
    "table1_error": (0.86, 2.84, 5.26, 8.30, 12.22),
    "regression": (0.217, 6.054, 8.036),
}


def _table1_sets(mu: tuple[float, ...], kappa: tuple[float, ...]) -> list[str]:
    """The ``--set`` arguments of a Table I sweep (kappa_c = kappa_g = kappa)."""
    return [
        "perturbation.scale=" + ",".join(f"{v:g}" for v in mu),
        "perturbation.kappa_c+perturbation.kappa_g=" + ",".join(f"{v:g}" for v in kappa),
    ]


def _sweep_command(problem: str, mu: tuple[float, ...], kappa: tuple[float, ...], t_end: float) -> str:
    """The ``hfo sweep`` command that prints the rows of one Table I column."""
    sets = " ".join(f"--set {s}" for s in _table1_sets(mu, kappa))
    return f"hfo sweep {problem} {sets} --sampling post_jump --t-end {t_end:g}"


def _error_by_mu(rows: list[dict[str, Any]]) -> dict[float, dict[str, Any]]:
    """Per mu: the range of the errors over kappa and whether A + A_hat is Hurwitz."""
    result: dict[float, dict[str, Any]] = {}
    for row in rows:
        entry = result.setdefault(row["perturbation.scale"], {"errors": [], "hurwitz": row["hurwitz"]})
        entry["errors"].append(row["asymptotic_error"])
    for entry in result.values():
        entry.update(min=float(np.min(entry["errors"])), max=float(np.max(entry["errors"])))
    return result


def _kappa_spread(by_mu: dict[float, dict[str, Any]]) -> float:
    """Largest relative spread (max - min) / max of the error over kappa, over the Hurwitz mu."""
    spreads = [(e["max"] - e["min"]) / e["max"] for e in by_mu.values() if e["hurwitz"]]
    return float(max(spreads, default=float("nan")))


def _cell(entry: dict[str, Any]) -> str:
    """One Table I cell: the error (its range over kappa when that matters) or the divergence."""
    if not entry["hurwitz"]:
        return f"diverges ({entry['max']:.3g} at t_end; A + A_hat not Hurwitz)"
    if np.isclose(entry["min"], entry["max"], rtol=1e-3):
        return f"{entry['max']:.3g}"
    spread = "" if np.isclose(entry["min"], entry["max"], rtol=0.05) else " (depends on kappa)"
    return f"{entry['min']:.3g} .. {entry['max']:.3g}{spread}"


def _write(path: Path, text: str) -> None:
    path.write_text(text)
    print(f"  wrote {path}")


def _figure1(analysis: ProblemAnalysis, perturbed: FOProblem, out: Path) -> dict[str, Any]:
    """Figure 1 under ``post_jump`` (which reproduces the caption) and under the default ``pre_jump``.

    Returns the final and late errors (over the last tau_max) of every nominal run and of the
    perturbed runs of the figures.
    """
    constants, t_end = analysis.constants, analysis.options.t_end
    nominal = {s.sampling: s for s in analysis.simulations if not s.perturbed}
    result: dict[str, Any] = {"t_end": t_end, "late_window": nominal[Sampling.PRE_JUMP].late_window}
    for sampling, run in nominal.items():
        low, high = run.late_range
        result[sampling.value] = {"error_final": run.error_final, "late_min": low, "late_max": high}
    for sampling in (Sampling.POST_JUMP, Sampling.PRE_JUMP):
        arc = simulate(perturbed, t_end, sampling=sampling, reset="mid", perturbed=True)
        label = rf"$\mathcal{{H}}_{{FO}}^{{\iota}}$, $\mu = 0.1$ ({sampling.value})"
        runs = {rf"$\mathcal{{H}}_{{FO}}$ ({sampling.value})": nominal[sampling].arc, label: arc}
        name = "figure1.png" if sampling is Sampling.POST_JUMP else f"figure1_{sampling.value}.png"
        plot_error(runs, constants.x_opt, constants, out / name, title="Figure 1", reference=frozenset([label]))
        run = SimulationSummary(sampling, True, arc, constants.x_opt, result["late_window"])
        result[sampling.value].update(perturbed_error_final=run.error_final, figure=name)
    return result


def _table1(perturbed: FOProblem, out: Path, quick: bool) -> dict[str, Any]:
    """Table I under each sampling semantics (A_hat = mu J) and under post_jump with A_hat = mu I."""
    mu = PAPER["table1_mu"][:2] if quick else PAPER["table1_mu"]
    kappa = PAPER["table1_kappa"][::4] if quick else PAPER["table1_kappa"]
    t_end = 10.0 if quick else 30.0
    keys = ["perturbation.scale", "perturbation.kappa_c", "perturbation.kappa_g"]
    table1: dict[str, Any] = {"mu": mu, "kappa": kappa, "t_end": t_end}
    for sampling in SAMPLINGS:
        rows = run_sweep(perturbed, _table1_sets(mu, kappa), what="simulate", sampling=sampling, t_end=t_end)
        _write(out / f"table1_{sampling.value}.tex", sweep_table(rows, keys))
        by_mu = _error_by_mu(rows)
        table1[sampling.value] = {"rows": rows, "by_mu": by_mu, "kappa_spread": _kappa_spread(by_mu)}
    identity = perturbed.replace(perturbation=dataclasses.replace(perturbed.perturbation, A_hat=np.eye(4)))
    identity.save(out / IDENTITY_FILE)
    print(f"  wrote {out / IDENTITY_FILE}")
    table1["identity_file"] = _shown(out / IDENTITY_FILE)
    rows = run_sweep(identity, _table1_sets(mu, kappa[:1]), what="simulate", sampling="post_jump", t_end=t_end)
    table1["identity_post_jump"] = {"rows": rows, "by_mu": _error_by_mu(rows)}
    return table1


def _rational(mu: np.ndarray, a: float, b: float) -> np.ndarray:
    """The error model a mu / (1 - b mu): zero at mu = 0, singular at mu = 1/b."""
    return a * mu / (1.0 - b * mu)


def _paper_fits(identity_by_mu: dict[float, dict[str, Any]]) -> dict[str, Any]:
    """Fits of the paper's Table I and how far the A_hat = mu I column is from it.

    Returns the least-squares a, b of :func:`_rational` with its largest residual, the quadratic
    least-squares coefficients (the paper's regression), and the largest relative deviation
    |ours / paper - 1| of the A_hat = mu I column over the mu simulated.
    """
    mu, error = np.asarray(PAPER["table1_mu"]), np.asarray(PAPER["table1_error"])
    (a, b), _ = curve_fit(_rational, mu, error, p0=(8.0, 0.4))
    ours = {m: e["max"] for m, e in identity_by_mu.items()}
    deviation = [abs(ours[m] / e - 1) for m, e in zip(mu.tolist(), error, strict=True) if m in ours]
    return {
        "rational_a": float(a),
        "rational_b": float(b),
        "rational_pole": float(1.0 / b),
        "rational_max_residual": float(np.max(np.abs(_rational(mu, a, b) - error))),
        "quadratic": [float(c) for c in np.polyfit(mu, error, 2)[::-1]],
        "identity_max_relative_deviation": float(max(deviation)),
    }


def run(out: Path, quick: bool) -> dict[str, Any]:
    """Compute everything, write the tables, figures, ``results.json`` and ``README.md`` to ``out``.

    Parameters
    ----------
    out
        Output directory (created if missing).
    quick
        Reduced Table I (two mu, two kappa), t_end 10 and no pre-feedback design.

    Returns
    -------
    dict
        Every number of the README (also written to ``results.json``).
    """
    started = time.perf_counter()
    out.mkdir(parents=True, exist_ok=True)
    nominal, perturbed = load_problem(NOMINAL), load_problem(PERTURBED)
    options = ReportOptions(t_end=10.0 if quick else 20.0, samplings=SAMPLINGS, eta=1.0, quick=quick)
    analysis = analyse_problem(nominal, options)
    checks = {s.value: report for s, report in analysis.checks.items()}
    _write(out / "constants.tex", constants_table(analysis.constants.to_dict()))
    _write(out / "verdicts.tex", verdict_table(checks))
    for sampling in ("pre_jump", "post_jump"):
        _write(out / f"check_{sampling}.tex", check_table(checks[sampling]))
    figure1 = _figure1(analysis, perturbed, out)
    table1 = _table1(perturbed, out, quick)
    if analysis.design is not None:
        _write(out / "design.tex", design_table(analysis.design.to_dict()))
        plot_tradeoff(analysis.design, out / "tradeoff.png", title="Section VI: pre-feedback design, eta = 1")
    margin = directional_margin(nominal.plant.A, np.ones((4, 4)))
    results = {
        "quick": quick,
        "paper": PAPER,
        "constants": analysis.constants.to_dict(),
        "verdicts": {s.value: analysis.verdict(s) for s in SAMPLINGS},
        "figure1": figure1,
        "margin": {
            "mu_star": margin.mu_star,
            "method": margin.method,
            "complex_stability_radius": analysis.margins["complex_stability_radius"],
            "complex_stability_radius_method": analysis.margins["method"],
        },
        "table1": table1,
        "fits": _paper_fits(table1["identity_post_jump"]["by_mu"]),
        "design": None if analysis.design is None else analysis.design.to_dict(),
        "design_error": analysis.design_error,
    }
    fits = results["fits"]
    print(
        f"  Table I fit: {fits['rational_a']:.4g} mu/(1 - {fits['rational_b']:.4g} mu), largest residual "
        f"{fits['rational_max_residual']:.2g}; A_hat = mu I deviates by at most "
        f"{100 * fits['identity_max_relative_deviation']:.1f}% from the paper"
    )
    _write(out / "results.json", json.dumps(jsonable(results), indent=1))
    _write(out / "README.md", readme(results))
    seconds = time.perf_counter() - started
    _write(out / TIMING, f"{'quick ' if quick else ''}run of studies/paper_section6/run.py: {seconds:.1f} s\n")
    return {**results, "seconds": seconds}


def _shown(path: Path) -> str:
    """``path`` relative to the repository root when it is inside it (the README's commands run there)."""
    return str(path.relative_to(ROOT)) if path.is_relative_to(ROOT) else str(path)


def _table1_markdown(results: dict[str, Any]) -> str:
    """Table I: the paper's column beside ours under each sampling and under A_hat = mu I."""
    table1, paper = results["table1"], results["paper"]
    names = [s.value for s in SAMPLINGS]
    header = "| mu | paper | " + " | ".join(f"{s} (A_hat = mu J)" for s in names) + " | post_jump, A_hat = mu I |"
    lines = [header, "|" + "---|" * (len(names) + 3)]
    for mu, paper_error in zip(paper["table1_mu"], paper["table1_error"], strict=True):
        if mu in table1["pre_jump"]["by_mu"]:
            cells = [_cell(table1[s]["by_mu"][mu]) for s in names] + [_cell(table1["identity_post_jump"]["by_mu"][mu])]
            lines.append(f"| {mu:g} | {paper_error:g} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def _provenance(results: dict[str, Any]) -> str:
    """Which numbers are certified, which computed in floating point, which simulated or estimated."""
    c, m, design = results["constants"], results["margin"], results["design"]
    certified = [s for s, v in results["verdicts"].items() if v["holds"] is True]
    design_r = (
        "" if design is None else f"; the design's r ({'certified' if design['r_certified'] else 'NOT certified'})"
    )
    return f"""- **certified**: the convergence verdict under {", ".join(certified) or "no sampling"} and its contraction factor
  (exact rational arithmetic on every period map); M ({"certified: Lyapunov SDP verified in exact rationals" if c["M_certified"] else "NOT certified"});
  r, r_proof, r_any_input ({"certified upper bounds, ball arithmetic" if c["r_certified"] else "NOT certified"}){design_r}.
- **floating point** (not certified): q and the step-size limits; the spectral radii of the period maps that witness
  divergence; mu* ({m["method"]}); the complex stability radius ({m["complex_stability_radius_method"]}); the fits of Table I.
- **simulated** (exact event-driven simulation in floating point, one admissible timing: reset `mid`): Figure 1's errors,
  the limit cycles, every Table I cell.
- **estimated**: M_sampled (a sampled supremum, a lower bound of the best M)."""


def _design_text(results: dict[str, Any]) -> str:
    """The best certified pre-feedback design for eta = 1, in one sentence."""
    c, design = results["constants"], results["design"]
    if design is None:
        return results["design_error"] or "not computed in --quick mode"
    poles = ", ".join(f"{re:.3g}" for re, _ in design["poles"])
    outcome = "achieved" if design["achieved"] else "NOT achieved: faster poles make M peak faster than rho' grows"
    return (
        f"best certified r = {design['r']:.4g} (open loop {c['r']:.4g}), closed-loop poles {poles}, "
        f"M = {design['M']:.3g}, rho' = {design['rho_used']:.3g}, floor r_any_input = {design['r_any_input']:.4g}; "
        f"eta = 1 is {outcome}"
    )


def _kappa_text(table1: dict[str, Any]) -> str:
    """Whether the Hurwitz cells of Table I depend on kappa, per sampling."""
    parts = []
    for sampling in SAMPLINGS:
        spread = table1[sampling.value]["kappa_spread"]
        verdict = "independent" if spread < KAPPA_RTOL else "depends"
        parts.append(f"`{sampling.value}` {verdict} (spread {100 * spread:.2g}%)")
    return "; ".join(parts)


def _mu_text(mu_star: float) -> str:
    """Table I's mu against the margin mu*: which are marginal, which unstable."""
    mu = np.asarray(PAPER["table1_mu"])
    marginal = mu[np.isclose(mu, mu_star, rtol=1e-6)]
    unstable = mu[(mu > mu_star) & ~np.isclose(mu, mu_star, rtol=1e-6)]
    words = []
    if marginal.size:
        words.append("mu = " + ", ".join(f"{v:g}" for v in marginal) + " is marginal")
    if unstable.size:
        words.append(", ".join(f"{v:g}" for v in unstable) + " give unstable plants: x diverges")
    return " and ".join(words) or "every mu of Table I is inside"


def readme(results: dict[str, Any]) -> str:
    """The study's findings, each with the command that shows it, from the numbers of this run."""
    c, f1, v, m = results["constants"], results["figure1"], results["verdicts"], results["margin"]
    table1, fits, paper = results["table1"], results["fits"], results["paper"]
    mu, kappa, sweep_t_end = table1["mu"], table1["kappa"], table1["t_end"]
    table_cmd = _sweep_command("problems/paper_section6_perturbed.toml", mu, kappa, sweep_t_end)
    identity_cmd = _sweep_command(table1["identity_file"], mu, kappa[:1], sweep_t_end)
    witness = {s: (v[s]["value"] or {}).get("witness") or {} for s in v}
    counts = ", ".join(str(k) for k in witness["pre_jump"].get("counts", [])) or "?"
    radius = {s: witness[s].get("spectral_radius_per_period", float("nan")) for s in witness}
    converging = [s for s in v if v[s]["holds"] is True]
    ours_01 = table1["post_jump"]["by_mu"][paper["table1_mu"][0]]["max"]
    regression = " + ".join(f"{x:g}{t}" for x, t in zip(paper["regression"], ("", " mu", " mu^2"), strict=True))
    quadratic = " + ".join(f"{x:.4g}{t}" for x, t in zip(fits["quadratic"], ("", " mu", " mu^2"), strict=True))
    window = f1["late_window"]
    mode = (
        "QUICK MODE (reduced Table I, t_end 10, no design): numbers are not the full study's. "
        if results["quick"]
        else ""
    )
    return f"""# Section VI of the paper, reproduced and checked

{mode}Generated by `python studies/paper_section6/run.py` (from the repository root; its run time goes to the
untracked `{TIMING}`); every number below comes from that run (`results.json`), and every command runs from the repository root. Tables
(`*.tex`, booktabs) and figures are beside this file. The paper's numbers are in the columns marked *paper*.
"Limit cycle" and "late error" mean the range of ||x - x̃|| over the last {window:g} s (tau_max) of a run.

## How each number was obtained

{_provenance(results)}

## What reproduces

| finding | paper | ours | command |
|---|---|---|---|
| asymptotic error of H_FO (Fig. 1, left) | {paper["nominal_error"]:.3g} | {f1["post_jump"]["error_final"]:.3g} at t = {f1["t_end"]:g} with `post_jump` sampling (simulated) | `hfo simulate problems/paper_section6.toml --t-end {f1["t_end"]:g} --sampling post_jump --reset mid` |
| the loop converges | yes | only with {", ".join(f"`{s}`" for s in converging) or "no sampling"}: certified, contraction {(v["post_jump"]["value"] or {}).get("global_contraction") or float("nan"):.4g} per input period on all of U | `hfo check problems/paper_section6.toml --sampling post_jump` |
| the kappa-independence of Table I (Hurwitz mu, spread over kappa below {100 * KAPPA_RTOL:g}%) | yes | {_kappa_text(table1)} | `{table_cmd}` (and `--sampling pre_jump`, `--sampling measured`) |

## What does not

1. **The sampling semantics decide convergence.** The equations as written (the jump map G2, `pre_jump`: y_s+ = H u + d with
   the *old* input) do not converge: ||x - x̃|| ends in a limit cycle between {f1["pre_jump"]["late_min"]:.3g} and
   {f1["pre_jump"]["late_max"]:.3g} (`figure1_pre_jump.png`); the period map with {counts} inner iterations has spectral
   radius {radius["pre_jump"]:.4g} > 1. A real sensor (`measured`, y_s = Psi x + d) also cycles
   ({f1["measured"]["late_min"]:.3g} .. {f1["measured"]["late_max"]:.3g}; radius {radius["measured"]:.4g}).
   Only `post_jump` (the steady state of the new input) gives the paper's {paper["nominal_error"]:.3g}.
   Command: `hfo check problems/paper_section6.toml` (and `--sampling measured`), table `verdicts.tex`.
2. **The stated tuning violates Lemma 3.** q = 1 - 2 gamma mu_u + gamma^2 L^2 = {c["q"]:.4g} > 1 although
   gamma = {c["gamma"]:g} < 2/(mu_u + L) = {c["gamma_max_paper"]:.4g}; q < 1 needs gamma < 2 mu_u/L^2 = {c["gamma_max_q"]:.4g}.
   A sound factor is ||I - gamma Qu|| = {c["contraction_factor"]:.4g}. Command: `hfo constants problems/paper_section6.toml`.
3. **A is defective**, one Jordan block at -3 (algebraic multiplicity {c["algebraic_multiplicity"]}, geometric
   {c["geometric_multiplicity"]}): no finite M gives ||e^(At)|| <= M e^(-3t). We use rho' = {c["rho_used"]:.4g}, the rho'
   that minimises r, with M = {c["M"]:.4g} ({"certified" if c["M_certified"] else "NOT certified"}: {c["provenance"]["M"]["method"].split("; ")[1].split(":")[0]}; sampled sup {c["M_sampled"]:.4g}, an estimate).
   Command: `hfo constants problems/paper_section6.toml`, `hfo plot problems/paper_section6.toml --kind bound -o rate.png`.
4. **r says little about the observed error.** r = {c["r"]:.4g} (r_proof = {c["r_proof"]:.4g}, the radius the proof supports with
   tau_max; r_any_input = {c["r_any_input"]:.4g}, what any input sequence in U would give; all certified upper bounds) against a
   simulated {f1["post_jump"]["error_final"]:.2g} (`post_jump`) or at most {f1["pre_jump"]["late_max"]:.3g} (`pre_jump`). Theorem 1's hypotheses fail
   anyway (items 2 and 3). Figure: `figure1.png`. Command: `hfo plot problems/paper_section6.toml --kind error --sampling post_jump -o error.png`.
5. **Table I's perturbations leave Assumption 1.** A + mu J stops being Hurwitz at mu* = {m["mu_star"]:.4g}
   ({m["method"]}), so {_mu_text(m["mu_star"])}, while the paper reports finite errors and says Assumption 1 still holds.
   The complex stability radius of A is {m["complex_stability_radius"]:.4g}. Command: `hfo margin problems/paper_section6.toml`.
6. **Table I does not reproduce** under the model as stated (asymptotic error = max ||x - x̃|| over the last tau_max of a
   {sweep_t_end:g} s run, x̃ the nominal optimum; tables `table1_<sampling>.tex`):

{_table1_markdown(results)}

   The paper's five numbers fit {fits["rational_a"]:.4g} mu/(1 - {fits["rational_b"]:.3g} mu) with largest residual
   {fits["rational_max_residual"]:.2g} (they are rounded to 0.01): zero at mu = 0 and singular only at mu = {fits["rational_pole"]:.3g},
   so the simulated perturbation was stable over all of Table I, whereas A + mu J is singular at mu* = {m["mu_star"]:.4g}; at
   mu = {paper["table1_mu"][0]:g} our `post_jump` error is {ours_01 / paper["table1_error"][0]:.3g} times the paper's. Its regression {regression}
   is the least-squares quadratic through those five numbers ({quadratic}), nothing more. The closest natural reading
   we found, A + mu I (last column), deviates from the paper by at most {100 * fits["identity_max_relative_deviation"]:.1f}% over
   mu = {", ".join(f"{x:g}" for x in mu)}: close, not exact; until the authors' code is available, Table I is not reproducible
   from the paper's description. Commands: `{table_cmd}`; A + mu I: `{identity_cmd}`.
7. **Remark 5's "any eta > 0" fails.** Pre-feedback design for eta = 1: {_design_text(results)}.
   Command: `hfo design problems/paper_section6.toml --eta 1`; figure `tradeoff.png`.
8. **Theorem 1's inequality is false as stated.** Its proof bounds the settling term after the
   first input change by q^(ell/2) [1 - e^(rho tau_min) e^(-rho t)], negative for t < tau_min where the term is zero,
   and drops the max(0, .) of ||phi||_A <= max(0, ||x - x̃|| - r). Where the constant term
   M^2 K (2 - e^(-rho tau_max) + q^(ell/2)) - M K (1 + q^(ell/2) e^(rho tau_min)) (K = ||B|| d_U/rho) is negative (q close
   to 1, M = 1), the inequality already fails at t = 0 for every solution that starts in A. The inequality the proof
   supports is max(0, M e^(-rho t) ||phi(0,0)||_A + (M r_proof - M K) e^(-rho t) - M K q^(ell/2) min(1, e^(rho (tau_min - t)))),
   equal to the paper's for t >= tau_min where that is non-negative (`theorem1_bound(..., corrected=True)`). Here
   Theorem 1's hypotheses fail (items 2 and 3), so the check is undecided for this problem. Command:
   `hfo check FILE` (check `theorem1_inequality`, false where the constant term is negative); reproduced on random
   problems against exact simulations by `pytest tests/test_theorem1_inequality.py`.
"""


def main() -> None:
    """``python studies/paper_section6/run.py [--quick] [--out DIR]``."""
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--quick", action="store_true", help="reduced Table I, shorter runs, no design (seconds)")
    parser.add_argument("--out", type=Path, default=ROOT / "reports" / "paper_section6", help="output directory")
    args = parser.parse_args()
    results = run(args.out.resolve(), args.quick)
    print(f"done in {results['seconds']:.1f} s: {args.out}/README.md")


if __name__ == "__main__":
    main()
