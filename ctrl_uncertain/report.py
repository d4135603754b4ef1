"""Files of a run: model.json, uncertain.json, lft.mat, the paper's figures, report.html.

:func:`write_outputs` reads a :class:`~ctrl_uncertain.app.pipeline.PipelineResult`
and writes everything into a temporary folder beside the destination, which is
swapped into place at the end, so a failed run never leaves a half-written
output folder, and a folder the package did not write is never replaced.
"""

from __future__ import annotations

import base64
import html
import json
import time
from pathlib import Path

import matplotlib
import numpy as np

from .atomic import atomic_write, check_folder_destination, staged_folder, write_manifest
from .plotting.report_figures import FIGURES, _fig07_pair, _sample_spread, draw_report_figures

__all__ = ["write_outputs", "check_output_folder", "FIGURES", "MANIFEST_NAME"]

#: File in every output folder listing what the run wrote: only such a folder is replaced.
MANIFEST_NAME = "ctrl_uncertain_manifest.json"
MANIFEST_TAG = "ctrl_uncertain.output/1"


def _model_json(result) -> dict:
    plants = []
    for model, sys in zip(result.identified.models, result.models, strict=True):
        modes = []
        for m in model.modes:
            diag = {
                label: {k: v for k, v in d.items() if k != "circle"}
                for label, d in m.diagnostics.items()
                if isinstance(d, dict) and "circle" in d
            }
            modes.append(
                {
                    "name": m.name,
                    "kind": m.kind,
                    "wn_rad_s": m.wn,
                    "f_hz": m.wn / (2 * np.pi),
                    "zeta": m.zeta,
                    "residues": np.asarray(m.residues).tolist(),
                    "circle_fit": diag,
                }
            )
        plants.append(
            {
                "name": model.name,
                "modes": modes,
                "feedthrough": np.asarray(model.feedthrough).tolist(),
                "delay_s": model.delay,
                "reduced_model": {k: np.asarray(getattr(sys, k)).tolist() for k in "ABCD"},
            }
        )
    return {
        "format": "ctrl_uncertain.model/1",
        "inputs": list(result.batch.inputs),
        "outputs": list(result.batch.outputs),
        "route": result.config.reduction["route"],
        "plants": plants,
    }


def _figures(result, folder: Path, progress: bool = False) -> float:
    """Draw the paper's figures into ``folder`` (:mod:`ctrl_uncertain.plotting.report_figures`)."""
    return draw_report_figures(result, folder, progress=progress)


def _embed(path: Path) -> str:
    data = base64.b64encode(path.read_bytes()).decode("ascii")
    return f'<img alt="{_esc(path.name)}" src="data:image/png;base64,{data}">'


def _table(rows, header) -> str:
    head = "".join(f"<th>{_esc(h)}</th>" for h in header)
    body = "".join("<tr>" + "".join(f"<td>{_esc(c)}</td>" for c in row) + "</tr>" for row in rows)
    return f"<table><thead><tr>{head}</tr></thead><tbody>{body}</tbody></table>"


def _spread(uss, result, n=100):
    """Max/min magnitude ratio (dB) over samples, median over frequency."""
    return float(np.median(_sample_spread(uss, result, n)))


def _esc(text) -> str:
    """HTML-escape a string (quotes too, so it is safe in attributes as well)."""
    return html.escape(str(text), quote=True)


def _frf(sys, omega) -> np.ndarray:
    """(ny, nu, L) by the batched kernel (closed-form modal blocks, else a solve per point)."""
    from .uncertainty import batch_frequency_response

    S = np.block([[sys.A, sys.B], [sys.C, sys.D]])[None]
    return batch_frequency_response(S, sys.nstates, omega, sys.dt)[0]


def _comparison_systems(result) -> list:
    """The systems behind ``result.comparison`` in its row order (see the pipeline)."""
    full = result.fit_separate.models[0].to_statespace()
    systems = [full]
    fused = result.fit.models[0].to_statespace()
    if fused.nstates < full.nstates:
        systems.append(fused)
    if result.truncation:
        systems += [result.truncation["truncated"], result.truncation["refined"]]
    systems.append(result.models[0])
    return systems if len(systems) == len(result.comparison) else []


def _band_mask(result) -> np.ndarray:
    """Frequencies of plant 0's grid inside a band of the mode table (the listed modes)."""
    omega = result.batch.omega
    mask = np.zeros(omega.size, dtype=bool)
    for m in result.modes:
        mask |= (omega >= m.band[0]) & (omega <= m.band[1])
    return mask


def _fit_errors(result):
    """Per comparison row: RMS relative error, whole band / listed bands / outside them,
    and where the final model misses the data most outside the bands."""
    data, omega = result.batch.frf[0], result.batch.omega
    inside = _band_mask(result)
    rows, worst = [], None
    for sys in _comparison_systems(result):
        e = np.abs(_frf(sys, omega) / data - 1.0)
        rms = [
            float(np.sqrt(np.mean(e[..., m] ** 2))) if m.any() else np.nan
            for m in (np.ones_like(inside), inside, ~inside)
        ]
        rows.append(rms)
        if (~inside).any():
            out = np.where(~inside, e, -np.inf)
            i, j, w = np.unravel_index(np.argmax(out), out.shape)
            worst = (i, j, float(result.batch.freq_hz[w]), float(e[i, j, w]))
    return rows, worst


def _fit_note(result, errors, worst) -> str:
    if worst is None or not errors:
        return "<p>The mode table's bands cover the whole measured band.</p>"
    i, j, f, e = worst
    whole, inside, outside = errors[-1]
    listed = ", ".join(_esc(m.name) for m in result.modes)
    top = max(m.band_hz[1] for m in result.modes)
    where = "above the last listed band" if f > top else "between the listed bands"
    return (
        "<p>The final model holds the listed modes (" + listed + ") and nothing else. "
        f"Inside their bands it misses the data by {100 * inside:.1f} % RMS, outside them "
        f"by {100 * outside:.1f} %: the whole-band {100 * whole:.1f} % is dominated by what "
        "the mode table leaves out. The misfit is "
        f"largest at <b>{f:.0f} Hz</b> on {_esc(result.batch.inputs[j])} → "
        f"{_esc(result.batch.outputs[i])} ({100 * e:.0f} %), {where} (highest listed band "
        f"edge {top:.0f} Hz): unlisted resonances and the residual of modes above the "
        "measured band. List such modes in the mode table, or keep the error in mind when "
        "the controller's bandwidth reaches there.</p>"
    )


def _containment(result):
    """Plants inside each model, the k-model's residuals, and what to say about them."""
    out = {}
    for u in (result.uncertain, result.uncertain_all):
        fits = [u.fit_delta(m) for m in result.models]
        resid = max(r for _, r in fits)
        in_box = sum(float(np.max(np.abs(d), initial=0.0)) <= 1 + 1e-6 for d, _ in fits)
        out[id(u)] = (sum(bool(u.contains(m)) for m in result.models), resid, in_box)
    return out


def _containment_note(result, contained, brief: bool = False) -> str:
    uss, uss_all, n = result.uncertain, result.uncertain_all, result.batch.n_plants
    got, resid, in_box = contained[id(uss)]
    if uss is uss_all or got == n:
        return f"<p>Every plant ({got} of {n}) is contained in the uncertain model.</p>"
    if brief:
        return (
            f"<p class='warn'>The {uss.n_params}-parameter model contains {got} of {n} "
            "plants: see the note at the top of the report.</p>"
        )
    ch = uss_all.characterization
    return (
        f"<p class='warn'><b>The {uss.n_params}-parameter model contains {got} of {n} "
        f"plants.</b> Why: the plants' entries vary in {ch.rank} directions and the model "
        f"keeps the best {uss.n_params} of them (eqs. 39–46); each plant is approximated by "
        "its projection onto that subspace, off by the discarded directions (largest "
        f"scaled entry residual {resid:.3g}; the projections of {in_box} plants lie in the "
        "box). What to do: for guarantees on the measured plants use the all-parameter "
        f"model ({uss_all.n_params} parameters, contains {contained[id(uss_all)][0]} of "
        f"{n}, at the price of a wider spread, section 6); or raise "
        "<code>uncertainty.n_params</code> until the residual and "
        "J<sub>k</sub>/J<sub>0</sub> are acceptable; and check a design on every "
        "identified plant (e.g. <code>control.feedback(G, design.K.negative)</code> per "
        "plant).</p>"
    )


def _fig06_note(result) -> str:
    t, omega = result.truncation, result.batch.omega
    full = _frf(t["full"], omega)
    err = {
        key: np.abs(_frf(t[key], omega) - full) / np.abs(full) for key in ("truncated", "refined")
    }
    change = np.max(np.abs(_frf(t["refined"], omega) - _frf(t["truncated"], omega)) / np.abs(full))
    return (
        "<p>Fig. 6: the reduced models lie on the full one (upper row); the lower row shows "
        f"their relative error, at most {100 * err['truncated'].max():.3g} % for balanced "
        f"truncation and {100 * err['refined'].max():.3g} % after the H2 refinement, which "
        f"moved the model by at most {change:.2g} (relative) on this plant.</p>"
    )


def _fig07_note(result) -> str:
    from .plotting.uncertainty import min_area_parallelogram
    from .uncertainty import vectorial_characterization

    pair, _ = _fig07_pair(result)
    try:
        _, exact = min_area_parallelogram(pair)
    except ValueError:
        return ""
    sdp = 4 * abs(np.linalg.det(vectorial_characterization(pair).M))
    return (
        "<p>Fig. 7: the red parallelogram is the paper's SDP (eqs. 37–38), which minimises "
        "the volume over shape matrices whose inverse is symmetric positive definite — a "
        f"convex formulation, not the minimum over all parallelograms: area {sdp:.3g} "
        f"against the exact minimum-area parallelogram of the same points, {exact:.3g} "
        "(green, computed in 2-D from the hull edges).</p>"
    )


def _toc(sections) -> str:
    items = "".join(f"<li><a href='#{sid}'>{_esc(title)}</a></li>" for sid, title in sections)
    return f"<nav><h2>Contents</h2><ol>{items}</ol></nav>"


def _section(sid: str, title: str) -> str:
    return f"<h2 id='{sid}'>{_esc(title)}</h2>"


SECTIONS = (
    ("data", "1. Data"),
    ("modes", "2. Mode table"),
    ("parameters", "3. Modal parameters per plant"),
    ("order", "4. Model order and fit to the data"),
    ("uncertainty", "5. Uncertainty: cost curve and chosen k"),
    ("conservatism", "6. Conservatism and containment: k parameters vs all"),
    ("using", "7. Using the result"),
    ("time", "8. Run time"),
)


def _report_html(result, folder: Path, timings: dict | None = None) -> str:
    t_report = time.perf_counter()
    batch, fit, uss, uss_all = result.batch, result.fit, result.uncertain, result.uncertain_all
    figs = {name: _embed(folder / name) for name in FIGURES if (folder / name).exists()}
    f_lo, f_hi = batch.freq_hz[[0, -1]]
    mode_rows = [
        (
            m.name,
            m.kind,
            f"{m.band_hz[0]:.1f} – {m.band_hz[1]:.1f}",
            ", ".join(f"{o}/{i}" for o, i in m.channels),
        )
        for m in result.modes
    ]
    param_rows = []
    for model in result.identified.models:
        for m in model.modes:
            arcs = [
                f"{d['arc_span_deg']:.0f}°"
                for d in m.diagnostics.values()
                if isinstance(d, dict) and "arc_span_deg" in d
            ]
            b0 = ", ".join(f"{v:.4g}" for v in np.asarray(m.residues).ravel() if v != 0)
            param_rows.append(
                (
                    model.name,
                    m.name,
                    f"{m.wn / (2 * np.pi):.2f}",
                    f"{m.zeta:.5f}",
                    b0,
                    ", ".join(arcs),
                )
            )
    errors, worst = _fit_errors(result)

    def pct(x):
        return "n/a" if not np.isfinite(x) else f"{100 * x:.2f} %"

    comp_rows = [
        (
            r["model"],
            r["states"],
            "n/a (rigid-body constants differ)"
            if np.isnan(r["h2_error"])
            else f"{r['h2_error']:.4g}",
            *(map(pct, errors[n]) if errors else (pct(r["fit_error"]), "n/a", "n/a")),
        )
        for n, r in enumerate(result.comparison)
    ]
    curve = uss_all.characterization.reduction.cost_curve
    cost_rows = [(k, f"{c:.4g}", f"{c / curve[0]:.3f}") for k, c in enumerate(curve[:12])]
    spread_k, spread_all = _spread(uss, result), _spread(uss_all, result)
    data_mag = np.abs(batch.frf)
    spread_data = float(np.median(20 * np.log10(data_mag.max(0) / data_mag.min(0))))
    contained = _containment(result)
    style = (
        "body{font-family:sans-serif;max-width:1100px;margin:2em auto;line-height:1.45}"
        "table{border-collapse:collapse;margin:1em 0}td,th{border:1px solid #bbb;"
        "padding:3px 8px;text-align:left}img{max-width:100%}code,pre{background:#f4f4f4}"
        ".warn{border-left:4px solid #c33;padding-left:8px}"
    )
    k = uss.n_params
    names = ", ".join(_esc(nm) for nm in uss.names)
    head = [
        "<!DOCTYPE html><html><head><meta charset='utf-8'><title>ctrl_uncertain report</title>"
        f"<style>{style}</style></head><body>",
        "<h1>Uncertain model of a batch of plants</h1>",
        f"<p>{batch.n_plants} plants, inputs {_esc(', '.join(batch.inputs))}, outputs "
        f"{_esc(', '.join(batch.outputs))}, {batch.n_freq} frequencies from {f_lo:.4g} to "
        f"{f_hi:.4g} Hz. Route: <b>{_esc(result.config.reduction['route'])}</b>. "
        f"Uncertain parameters: {names}.</p>",
        _containment_note(result, contained),
        _toc(SECTIONS),
    ]
    body = [
        _section(*SECTIONS[0]),
        figs.get("fig01_frf.png", ""),
        _section(*SECTIONS[1]),
        _table(mode_rows, ["mode", "kind", "band [Hz]", "channels"]),
        _section(*SECTIONS[2]),
        "<p>Circle fit on dense points of a nominal vector-fitting curve (eqs. 2–5), data "
        f"fusion of shared modes (eqs. 7–10){', then a joint polish' if fit.polish else ''}."
        " The table gives the final values; the arc column is the circle-fit diagnostic "
        "(angle covered per channel). The title of Fig. 2 gives the circle fit's own "
        "values (before the polish) beside them.</p>",
        _table(param_rows, ["plant", "mode", "f [Hz]", "ζ", "b0 per channel", "arc"]),
        figs.get("fig02_circle_fit.png", ""),
        figs.get("fig04_sweep_rate.png", ""),
        _section(*SECTIONS[3]),
        "<p>Plant " + _esc(batch.plants[0]) + ": H2 error J<sub>mr</sub> (eq. 24) to the "
        "unfused model, and RMS relative error |G/F − 1| against the data over the whole "
        "band, inside the bands of the listed modes, and outside them.</p>",
        _table(
            comp_rows,
            [
                "model",
                "states",
                "J_mr to full model",
                "fit error, whole band",
                "in the listed modes' bands",
                "outside them",
            ],
        ),
        _fit_note(result, errors, worst),
        figs.get("fig03_fusion.png", ""),
        figs.get("fig05_pointwise.png", ""),
        "<p>Fig. 6: the reduced models lie on the full one; the lower row shows their "
        "relative error.</p>"
        if "fig06_truncation.png" in figs
        else "",
        figs.get("fig06_truncation.png", ""),
        _section(*SECTIONS[4]),
        f"<p>{len(uss_all.characterization.fixed) - int(np.sum(uss_all.characterization.fixed))}"
        f" model entries vary across plants; they span {uss_all.n_params} directions. "
        f"Chosen k = <b>{k}</b>: J<sub>{k}</sub>/J<sub>0</sub> = {curve[k] / curve[0]:.3f} "
        "(eq. 41).</p>",
        _table(cost_rows, ["k", "J_k", "J_k / J_0"]),
        _fig07_note(result),
        figs.get("fig07_characterization.png", ""),
        figs.get("fig08_cost_curve.png", ""),
        _section(*SECTIONS[5]),
        "<p>Median over frequency and channels of the max/min magnitude ratio across 100 random "
        "samples (uncertain models) or across the plants (data). Keeping every parameter "
        "reproduces every plant but spreads wider than the data (paper Figs. 9–10; the "
        "lower rows of the figures show the spread against frequency on a common "
        "axis).</p>",
        _table(
            [
                (f"{k} parameters", f"{spread_k:.2f} dB", contained[id(uss)][0]),
                (
                    f"all ({uss_all.n_params})",
                    f"{spread_all:.2f} dB",
                    contained[id(uss_all)][0],
                ),
                ("measured plants", f"{spread_data:.2f} dB", ""),
            ],
            ["model", "median magnitude spread", f"plants contained (of {batch.n_plants})"],
        ),
        _containment_note(result, contained, brief=True),
        figs.get("fig09_samples_k.png", ""),
        figs.get("fig10_samples_all.png", ""),
        _section(*SECTIONS[6]),
        "<p>Python:</p><pre><code>import ctrl_uncertain as cu\n"
        "uss = cu.UncertainStateSpace.load('uncertain.json')\n"
        "M, blocks = uss.lft()        # F_u(M, diag(δ_i I)) == uss(δ)\n"
        "plants = uss.sample(100, seed=0)</code></pre>",
        "<p>MATLAB (Robust Control Toolbox), from <code>lft.mat</code> (parameter names, "
        "ranges and signal names travel with it):</p><pre><code>"
        "s = load('lft.mat');\nDelta = [];\nfor i = 1:numel(s.names)\n"
        "  p = ureal(s.names{i}, s.centres(i), 'Range', s.ranges(i, :));\n"
        "  d = (p - s.centres(i)) / s.halfwidths(i);      % |d| &lt;= 1\n"
        "  Delta = blkdiag(Delta, d*eye(double(s.blocks(i))));\nend\n"
        "M = ss(s.MA, s.MB, s.MC, s.MD, 'InputName', s.M_inputs, 'OutputName', s.M_outputs);\n"
        "usys = lft(Delta, M);   % uss with inputs s.input_labels, outputs s.output_labels"
        "</code></pre>",
    ]
    times = dict(result.timings)
    times.update(timings or {})
    times["report"] = time.perf_counter() - t_report
    total = sum(times.values())
    tail = [
        _section(*SECTIONS[7]),
        _table(
            [(name, f"{t:.1f} s") for name, t in times.items()] + [("total", f"{total:.1f} s")],
            ["stage", "time"],
        ),
        "</body></html>",
    ]
    return "\n".join(head + body + tail)


def check_output_folder(folder) -> Path:
    """Check, before any compute, that the outputs of a run may go to ``folder``.

    The outputs replace ``folder`` only if it is absent, empty, or was written by
    an earlier run (its ``ctrl_uncertain_manifest.json`` lists every file in it):
    a user's folder, the working folder, ``/`` or an existing file are refused.
    The parent must be writable.

    Parameters
    ----------
    folder : str or path-like
        The output folder.

    Returns
    -------
    Path
        The folder, absolute.

    Raises
    ------
    ValueError
        If the outputs may not be written there (the message names the path).
    """
    return check_folder_destination(folder, MANIFEST_NAME, MANIFEST_TAG)


def write_outputs(result, folder, progress: bool = False) -> Path:
    """Write every file of a run into ``folder`` (replaced atomically).

    The files are written into a staging folder beside ``folder`` and swapped in
    when complete (:func:`ctrl_uncertain.atomic.staged_folder`): a failed or
    killed run leaves the previous outputs in place, and a folder this package
    did not write is never replaced (see :func:`check_output_folder`).

    Parameters
    ----------
    result : PipelineResult
        What :func:`~ctrl_uncertain.app.pipeline.run_pipeline` returned.
    folder : str or path-like
        Output folder; created, or replaced as a whole if an earlier run wrote it.
    progress : bool, optional
        Show a progress bar over the figures (the longest part, ~10-20 s for the demo).

    Returns
    -------
    Path
        The output folder, holding ``model.json``, ``uncertain.json``, ``lft.mat``,
        ``figures/fig01…fig10*.png``, ``report.html`` and the manifest
        ``ctrl_uncertain_manifest.json`` (the list of files the run wrote).

    Raises
    ------
    ValueError
        If ``folder`` may not be written (see :func:`check_output_folder`).
    """
    matplotlib.use("Agg")
    dest = check_output_folder(folder)
    with staged_folder(dest, MANIFEST_NAME, MANIFEST_TAG) as tmp:
        figures = tmp / "figures"
        figures.mkdir()
        with atomic_write(tmp / "model.json", "w") as (handle, _):
            json.dump(_model_json(result), handle, indent=1)
        result.uncertain.save(tmp / "uncertain.json")
        result.uncertain.to_mat(tmp / "lft.mat")
        fig_time = _figures(result, figures, progress=progress)
        report = _report_html(result, figures, timings={"figures": fig_time})
        with atomic_write(tmp / "report.html", "w") as (handle, _):
            handle.write(report)
        write_manifest(tmp, MANIFEST_NAME, MANIFEST_TAG, written_by="ctrl_uncertain")
    return dest
