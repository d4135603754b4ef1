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
from pathlib import Path

import matplotlib
import numpy as np

from .atomic import atomic_write, check_folder_destination, staged_folder, write_manifest

__all__ = ["write_outputs", "check_output_folder", "FIGURES", "MANIFEST_NAME"]

#: File in every output folder listing what the run wrote: only such a folder is replaced.
MANIFEST_NAME = "ctrl_uncertain_manifest.json"
MANIFEST_TAG = "ctrl_uncertain.output/1"

#: File names of the figures, in the paper's order.
FIGURES = (
    "fig01_frf.png",
    "fig02_circle_fit.png",
    "fig03_fusion.png",
    "fig04_sweep_rate.png",
    "fig05_pointwise.png",
    "fig06_truncation.png",
    "fig07_characterization.png",
    "fig08_cost_curve.png",
    "fig09_samples_k.png",
    "fig10_samples_all.png",
)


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


def _figures(result, folder: Path) -> None:
    import matplotlib.pyplot as plt

    from . import plotting

    batch, fit = result.batch, result.fit
    draw = {
        "fig01_frf.png": lambda: plotting.plot_batch(batch),
        "fig02_circle_fit.png": lambda: plotting.plot_circle_fit(fit, batch, 0),
        "fig03_fusion.png": lambda: plotting.plot_modal_fit(
            batch, 0, [result.fit_separate, fit], labels=_fit_labels(result)
        ),
        "fig04_sweep_rate.png": lambda: plotting.plot_sweep_rates(fit, 0),
        "fig05_pointwise.png": lambda: plotting.plot_pointwise_refinement(
            result.pointwise[0], title=f"{batch.plants[0]}: pointwise refinement (paper Fig. 5)"
        ),
        "fig06_truncation.png": lambda: plotting.plot_reduction(
            result.truncation["full"],
            result.truncation["truncated"],
            result.truncation["refined"],
            omega=batch.omega,
        ),
        "fig07_characterization.png": lambda: _fig07(result),
        "fig08_cost_curve.png": lambda: plotting.plot_cost_curve(
            result.uncertain_all.characterization, mark=result.uncertain.n_params
        ),
        "fig09_samples_k.png": lambda: _samples_figure(
            result, result.uncertain, f"{result.uncertain.n_params} uncertain parameters", 9
        ),
        "fig10_samples_all.png": lambda: _samples_figure(
            result, result.uncertain_all, f"all {result.uncertain_all.n_params} parameters", 10
        ),
    }
    for name in FIGURES:
        if name == "fig05_pointwise.png" and not result.pointwise:
            continue
        if name == "fig06_truncation.png" and not result.truncation:
            continue
        if name == "fig04_sweep_rate.png" and not any(
            "fused" in m.diagnostics for m in fit.models[0].modes
        ):
            continue  # no mode was fused (fuse = false, or no shared mode)
        fig = draw[name]()
        fig = fig if hasattr(fig, "savefig") else fig.figure
        fig.savefig(folder / name, dpi=110)
        plt.close(fig)


def _samples_figure(result, uss, what: str, number: int):
    """Bode magnitudes of random samples over the data (paper Figs. 9 and 10)."""
    from .plotting import plot_uncertain_bode

    batch = result.batch
    return plot_uncertain_bode(
        uss,
        n=result.config.output["samples"],
        omega=batch.omega,
        data=(batch.omega, batch.frf),
        title=f"{result.config.output['samples']} random samples, {what} (paper Fig. {number})",
    )


def _fit_labels(result):
    return [
        f"no fusion, {result.fit_separate.models[0].n_states} states",
        f"{'fusion' if result.fit.fuse else 'no fusion'}, {result.fit.models[0].n_states} states",
    ]


def _fig07(result):
    """Two most correlated varying entries of the models, box and parallelogram (Fig. 7)."""
    from .plotting import plot_characterization_2d
    from .uncertainty import scalar_characterization, vectorial_characterization

    entries = result.uncertain_all.entries
    values = np.array([[_entry(sys, e) for e in entries] for sys in result.models])
    varying = np.flatnonzero(values.std(0) > 0)
    corr = np.corrcoef(values[:, varying].T)
    np.fill_diagonal(corr, 0)
    a, b = np.unravel_index(np.argmax(np.abs(corr)), corr.shape)
    i, j = varying[a], varying[b]
    # normalised as in eq. 44, so the box is [-1, 1]² and the correlation shows (Fig. 7)
    raw = values[:, [i, j]]
    qbar, m = scalar_characterization(raw)
    pair = (raw - qbar) / np.diag(m)
    labels = [f"{entries[i]}, normalised (eq. 44)", f"{entries[j]}, normalised (eq. 44)"]
    return plot_characterization_2d(
        pair, scalar_characterization(pair), vectorial_characterization(pair), labels=labels
    )


def _entry(sys, label: str) -> float:
    """Value of an entry labelled like ``"B[3, 1]"`` (UncertainStateSpace.entries)."""
    matrix, rest = label.split("[", 1)
    i, j = (int(v) for v in rest.rstrip("]").split(","))
    return float(np.asarray(getattr(sys, matrix))[i, j])


def _embed(path: Path) -> str:
    data = base64.b64encode(path.read_bytes()).decode("ascii")
    return f'<img alt="{_esc(path.name)}" src="data:image/png;base64,{data}">'


def _esc(text) -> str:
    """HTML-escape a string (quotes too, so it is safe in attributes as well)."""
    return html.escape(str(text), quote=True)


def _table(rows, header) -> str:
    head = "".join(f"<th>{_esc(h)}</th>" for h in header)
    body = "".join("<tr>" + "".join(f"<td>{_esc(c)}</td>" for c in row) + "</tr>" for row in rows)
    return f"<table><thead><tr>{head}</tr></thead><tbody>{body}</tbody></table>"


def _spread(uss, result, n=100):
    """Max/min magnitude ratio (dB) over samples, median over frequency."""
    resp = uss.frequency_response(result.batch.omega, n=n, seed=0)
    mag = np.abs(resp)
    return float(np.median(20 * np.log10(mag.max(0) / mag.min(0))))


def _report_html(result, folder: Path) -> str:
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
    comp_rows = [
        (
            r["model"],
            r["states"],
            "n/a (rigid-body constants differ)"
            if np.isnan(r["h2_error"])
            else f"{r['h2_error']:.4g}",
            f"{100 * r['fit_error']:.2f} %",
        )
        for r in result.comparison
    ]
    curve = uss_all.characterization.reduction.cost_curve
    cost_rows = [(k, f"{c:.4g}", f"{c / curve[0]:.3f}") for k, c in enumerate(curve[:12])]
    spread_k, spread_all = _spread(uss, result), _spread(uss_all, result)
    data_mag = np.abs(batch.frf)
    spread_data = float(np.median(20 * np.log10(data_mag.max(0) / data_mag.min(0))))
    contained = {id(u): sum(bool(u.contains(m)) for m in result.models) for u in (uss, uss_all)}
    timing = ", ".join(f"{k} {v:.1f} s" for k, v in result.timings.items())
    style = (
        "body{font-family:sans-serif;max-width:1100px;margin:2em auto;line-height:1.45}"
        "table{border-collapse:collapse;margin:1em 0}td,th{border:1px solid #bbb;"
        "padding:3px 8px;text-align:left}img{max-width:100%}code,pre{background:#f4f4f4}"
    )
    k = uss.n_params
    parts = [
        f"<!DOCTYPE html><html><head><meta charset='utf-8'><title>ctrl_uncertain report</title>"
        f"<style>{style}</style></head><body>",
        "<h1>Uncertain model of a batch of plants</h1>",
        # every user string (names, config values) is escaped: a channel named
        # "<img src=x onerror=...>" must show as text, never run
        f"<p>{batch.n_plants} plants, inputs {_esc(', '.join(batch.inputs))}, outputs "
        f"{_esc(', '.join(batch.outputs))}, {batch.n_freq} frequencies from {f_lo:.4g} to "
        f"{f_hi:.4g} Hz. Route: <b>{_esc(result.config.reduction['route'])}</b>. "
        f"Run time: {_esc(timing)}.</p>",
        "<h2>1. Data</h2>",
        figs.get("fig01_frf.png", ""),
        "<h2>2. Mode table</h2>",
        _table(mode_rows, ["mode", "kind", "band [Hz]", "channels"]),
        "<h2>3. Modal parameters per plant</h2>",
        "<p>Circle fit on dense points of a nominal vector-fitting curve (eqs. 2–5), data "
        f"fusion of shared modes (eqs. 7–10){', then a joint polish' if fit.polish else ''}."
        " The arc column is the circle-fit diagnostic (angle covered per channel).</p>",
        _table(param_rows, ["plant", "mode", "f [Hz]", "ζ", "b0 per channel", "arc"]),
        figs.get("fig02_circle_fit.png", ""),
        figs.get("fig04_sweep_rate.png", ""),
        "<h2>4. Model order: fusion vs truncation</h2>",
        "<p>Plant " + _esc(batch.plants[0]) + ": H2 error J<sub>mr</sub> (eq. 24) to "
        "the unfused model and RMS relative error against the data.</p>",
        _table(comp_rows, ["model", "states", "J_mr to full model", "fit error vs data"]),
        figs.get("fig03_fusion.png", ""),
        figs.get("fig05_pointwise.png", ""),
        figs.get("fig06_truncation.png", ""),
        "<h2>5. Uncertainty: cost curve and chosen k</h2>",
        f"<p>{len(uss_all.characterization.fixed) - int(np.sum(uss_all.characterization.fixed))}"
        f" model entries vary across plants; they span {uss_all.n_params} directions. "
        f"Chosen k = <b>{k}</b>: J<sub>{k}</sub>/J<sub>0</sub> = {curve[k] / curve[0]:.3f} "
        "(eq. 41).</p>",
        _table(cost_rows, ["k", "J_k", "J_k / J_0"]),
        figs.get("fig07_characterization.png", ""),
        figs.get("fig08_cost_curve.png", ""),
        "<h2>6. Conservatism: k parameters vs all</h2>",
        "<p>Median over frequency of the max/min magnitude ratio across 100 random "
        "samples (uncertain models) or across the plants (data). Keeping every parameter "
        "reproduces every plant but spreads wider than the data (paper Figs. 9–10).</p>",
        _table(
            [
                (f"{k} parameters", f"{spread_k:.2f} dB", contained[id(uss)]),
                (f"all ({uss_all.n_params})", f"{spread_all:.2f} dB", contained[id(uss_all)]),
                ("measured plants", f"{spread_data:.2f} dB", ""),
            ],
            ["model", "median magnitude spread", f"plants contained (of {batch.n_plants})"],
        ),
        figs.get("fig09_samples_k.png", ""),
        figs.get("fig10_samples_all.png", ""),
        "<h2>7. Using the result</h2>",
        "<p>Python:</p><pre><code>import ctrl_uncertain as cu\n"
        "uss = cu.UncertainStateSpace.load('uncertain.json')\n"
        "M, blocks = uss.lft()        # F_u(M, diag(δ_i I)) == uss(δ)\n"
        "plants = uss.sample(100, seed=0)</code></pre>",
        "<p>MATLAB (Robust Control Toolbox), from <code>lft.mat</code>:</p><pre><code>"
        "s = load('lft.mat');\nDelta = [];\nfor i = 1:numel(s.names)\n"
        "  d = ureal(s.names{i}, 0, 'Range', [-1 1]);\n"
        "  Delta = blkdiag(Delta, d*eye(double(s.blocks(i))));\nend\n"
        "M = ss(s.MA, s.MB, s.MC, s.MD);\nusys = lft(Delta, M);   % uss object"
        "</code></pre>",
        "</body></html>",
    ]
    return "\n".join(parts)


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


def write_outputs(result, folder) -> Path:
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
        _figures(result, figures)
        report = _report_html(result, figures)
        with atomic_write(tmp / "report.html", "w") as (handle, _):
            handle.write(report)
        write_manifest(tmp, MANIFEST_NAME, MANIFEST_TAG, written_by="ctrl_uncertain")
    return dest
