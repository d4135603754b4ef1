"""Test plants that do not come from the package's own generator."""

import numpy as np

import ctrl_uncertain as cu


def mass_spring_chain(n_plants=5, seed=0, free=False, noise=0.005, n_freq=3000, delay=0.0):
    """Position of mass 3 per force on masses 1 and 3 of a 3-mass chain.

    Damping is not proportional (M⁻¹C and M⁻¹K do not commute), so the modes have
    complex residues: the data are not a sum of real-b0 modes. Returns the batch and
    the true (wn, zeta) of each flexible mode, arrays of shape (plants, modes).
    """
    rng = np.random.default_rng(seed)
    omega = np.geomspace(0.5 if free else 1.0, 1000.0, n_freq)
    m = np.array([1.0, 0.5, 0.2])
    c = np.array([0.0 if free else 4.0, 0.6, 0.3])

    def chain_matrix(v):
        return np.array([[v[0] + v[1], -v[1], 0], [-v[1], v[1] + v[2], -v[2]], [0, -v[2], v[2]]])

    frf, wn, zeta = [], [], []
    for _ in range(n_plants):
        k = np.array([0.0 if free else 1e4, 2e4, 1.5e4]) * (1 + 0.02 * rng.standard_normal(3))
        mass, stiff, damp = np.diag(m), chain_matrix(k), chain_matrix(c)
        g = np.linalg.inv(
            stiff - omega[:, None, None] ** 2 * mass + 1j * omega[:, None, None] * damp
        )
        h = g[:, 2, [0, 2]].T[None] * np.exp(-1j * omega * delay)
        e = (rng.standard_normal(h.shape) + 1j * rng.standard_normal(h.shape)) / np.sqrt(2)
        frf.append(h * (1.0 + noise * e))
        a = np.block(
            [
                [np.zeros((3, 3)), np.eye(3)],
                [-np.linalg.solve(mass, stiff), -np.linalg.solve(mass, damp)],
            ]
        )
        lam = np.linalg.eigvals(a)
        lam = lam[(lam.imag > 0) & (np.abs(lam) > 1.0)]
        lam = lam[np.argsort(np.abs(lam))]
        wn.append(np.abs(lam))
        zeta.append(-lam.real / np.abs(lam))
    batch = cu.FRFBatch(omega, np.stack(frf), inputs=("f1", "f3"), outputs=("x3",))
    return batch, np.array(wn), np.array(zeta)
