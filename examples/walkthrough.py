"""From FRF files to a robust-synthesis-ready LFT, in one script.

Steps: synthetic batch -> .npz/.csv files -> load -> suggest_modes -> TOML mode table
(the designer's edit point) -> fit_modal -> modal state-space models ->
UncertainStateSpace with 3 real parameters -> LFT, JSON and MATLAB exports.

    python examples/walkthrough.py --out walkthrough_out --plants 15
"""

import argparse
from pathlib import Path

import numpy as np

import ctrl_uncertain as cu


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default="examples_out", help="output folder")
    parser.add_argument("--plants", type=int, default=15, help="number of drives")
    parser.add_argument("--params", type=int, default=3, help="uncertain parameters kept")
    parser.add_argument("--seed", type=int, default=0, help="random seed")
    args = parser.parse_args(argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)

    # 1. "Measure" a batch and write it the way a lab would hand it over.
    batch, _ = cu.datasets.dual_stage_hdd(n_plants=args.plants, seed=args.seed)
    batch.save(out / "batch.npz")
    batch.save(out / "batch.csv")

    # 2. Load it back (either file gives the same batch).
    batch = cu.FRFBatch.load(out / "batch.csv")
    assert batch.equals(cu.FRFBatch.load(out / "batch.npz"))
    print(
        f"{batch.n_plants} plants, inputs {batch.inputs}, outputs {batch.outputs}, "
        f"{batch.n_freq} frequencies {batch.freq_hz[0]:.0f}-{batch.freq_hz[-1]:.0f} Hz"
    )

    # 3. Mode table: propose, write to TOML (edit it by hand if needed), read back.
    modes = cu.suggest_modes(batch)
    cu.save_modes(modes, out / "modes.toml")
    modes = cu.load_modes(out / "modes.toml")
    print(cu.modes_table(modes))

    # 4. Circle fits with data fusion -> one canonical modal model per plant.
    fit = cu.fit_modal(batch, modes, fuse=True, progress=False)
    models = fit.statespaces()
    print(
        f"modal models: {models[0].nstates} states, "
        f"{models[0].ninputs} inputs, {models[0].noutputs} output(s)"
    )

    # 5. Uncertain model with few real parameters, |delta_i| <= 1.
    uss = cu.UncertainStateSpace.from_models(models, n_params=args.params)
    ch = uss.characterization
    print(f"uncertain parameters: {uss.names}")
    print(
        "approximation cost J_k, k = 0..: "
        + " ".join(f"{j:.3g}" for j in ch.cost_curve[: args.params + 3])
    )

    # 6. Exact LFT: F_u(M, diag(delta_i I_{blocks[i]})) == uss(delta).
    M, blocks = uss.lft()
    nw = sum(blocks)
    print(
        f"LFT plant M: {M.nstates} states, {M.ninputs} inputs, {M.noutputs} outputs; "
        f"first {nw} I/Os are the Delta channels, repetitions {blocks}"
    )
    delta = np.full(uss.n_params, 0.5)
    err = np.max(np.abs(cu.lft(M, delta, blocks)(1e4j) - uss(delta)(1e4j)))
    print(f"check F_u(M, Delta) == uss(delta) at 1.6 kHz: max |difference| = {err:.2e}")

    # 7. Exports for robust synthesis (Python or MATLAB).
    uss.save(out / "uncertain.json")
    uss.to_mat(out / "lft.mat")
    again = cu.UncertainStateSpace.load(out / "uncertain.json")
    assert again.n_params == uss.n_params
    print(f"wrote {', '.join(p.name for p in sorted(out.iterdir()))} in {out}")


if __name__ == "__main__":
    main()
