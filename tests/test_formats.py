import os
from pathlib import Path

import numpy as np
import pytest

import ctrl_uncertain as cu
from ctrl_uncertain.atomic import atomic_write


@pytest.fixture
def batch():
    b, _ = cu.datasets.dual_stage_hdd(n_plants=3, n_freq=200, seed=3)
    return b


@pytest.mark.parametrize("suffix", [".npz", ".mat", ".csv"])
def test_round_trip_exact(batch, tmp_path, suffix):
    path = tmp_path / f"batch{suffix}"
    batch.save(path)
    back = cu.FRFBatch.load(path)
    assert back.equals(batch)
    assert [p.name for p in tmp_path.iterdir()] == [path.name]  # no temp file left


def test_round_trip_uff(batch, tmp_path):
    pytest.importorskip("pyuff")
    path = tmp_path / "batch.uff"
    batch.save(path)
    back = cu.FRFBatch.load(path)
    np.testing.assert_array_equal(back.frf, batch.frf)
    np.testing.assert_allclose(back.omega, batch.omega, rtol=4e-16, atol=0)
    assert (back.plants, back.outputs, back.inputs) == (batch.plants, batch.outputs, batch.inputs)


def test_single_io_mat_shape(tmp_path):
    b = cu.FRFBatch([1.0, 2.0, 3.0], np.ones((1, 1, 1, 3)) * (1 + 2j))
    b.save(tmp_path / "one.mat")
    assert cu.FRFBatch.load(tmp_path / "one.mat").equals(b)


def test_csv_hz_header(tmp_path):
    path = tmp_path / "hz.csv"
    path.write_text("frequency [Hz],a|y|u|re,a|y|u|im\n1,1.5,-2\n2,3,4\n")
    b = cu.FRFBatch.load(path)
    np.testing.assert_allclose(b.omega, 2 * np.pi * np.array([1.0, 2.0]))
    np.testing.assert_array_equal(b.frf[0, 0, 0], [1.5 - 2j, 3 + 4j])


@pytest.mark.parametrize(
    ("content", "match"),
    [
        ("time [s],a|y|u|re,a|y|u|im\n1,1,2\n", "first CSV column"),
        ("omega [rad/s],a|y|u|re\n1,1\n", "column 2 'a|y|u|re' has no matching 'a|y|u|im'"),
        ("omega [rad/s],a|y|u|re,a|y|u|im\n1,x,2\n", r"row 1 \(line 2\), column 2.*'x' is not"),
        ("omega [rad/s],a|y|re,a|y|im\n1,1,2\n", "PLANT|OUTPUT|INPUT"),
        ("omega [rad/s],a|y|u|re,a|y|u|im\n", "at least one data row"),
        ("omega [rad/s],a|y|u|re,a|y|u|im\n2,1,2\n1,1,2\n", "strictly increasing"),
    ],
)
def test_bad_csv(tmp_path, content, match):
    path = tmp_path / "bad.csv"
    path.write_text(content)
    with pytest.raises(ValueError, match=match):
        cu.FRFBatch.load(path)


def test_corrupt_files(tmp_path, batch):
    for suffix in (".npz", ".mat"):
        path = tmp_path / f"bad{suffix}"
        path.write_bytes(b"not a real file at all" * 10)
        with pytest.raises(ValueError, match="corrupt|unreadable|bad"):
            cu.FRFBatch.load(path)
    # a valid npz that is not an FRF batch
    path = tmp_path / "other.npz"
    np.savez(path, x=np.arange(3))
    with pytest.raises(ValueError, match="missing field"):
        cu.FRFBatch.load(path)
    with pytest.raises(ValueError, match="no such file"):
        cu.FRFBatch.load(tmp_path / "absent.npz")
    with pytest.raises(ValueError, match="suffix"):
        batch.save(tmp_path / "batch.xyz")


def test_mislabelled_npz(tmp_path, batch):
    path = tmp_path / "tagged.npz"
    np.savez(path, format=np.array("something/else"), omega=batch.omega)
    with pytest.raises(ValueError, match="format tag"):
        cu.FRFBatch.load(path)


def test_atomic_write_leaves_nothing_on_failure(tmp_path):
    target = tmp_path / "x.bin"
    target.write_bytes(b"old")
    with pytest.raises(RuntimeError), atomic_write(target) as (handle, _):
        handle.write(b"half")
        raise RuntimeError("crash")
    assert target.read_bytes() == b"old"
    assert sorted(os.listdir(tmp_path)) == ["x.bin"]


def test_csv_rejects_bad_names(tmp_path):
    b = cu.FRFBatch([1.0, 2.0], np.ones((1, 1, 1, 2)), plants=("a|b",))
    with pytest.raises(ValueError, match="cannot be written to CSV"):
        b.save(tmp_path / "x.csv")
    assert not list(tmp_path.iterdir())


# ---------------------------------------------------------------------------- issue 16
def _mat(path, **variables):
    import scipy.io

    scipy.io.savemat(path, variables)


def _mat_fields(batch):
    names = {}
    for key in ("inputs", "outputs", "plants"):
        cell = np.empty(len(getattr(batch, key)), dtype=object)
        cell[:] = list(getattr(batch, key))
        names[key] = cell
    return names


def test_mat_frf_axes_are_checked(tmp_path, batch):
    """A transposed frf with the right element count is refused, not scrambled (item 5)."""
    names = _mat_fields(batch)
    omega = {"omega": batch.omega, "omega_unit": "rad/s"}
    _mat(tmp_path / "t.mat", frf=np.transpose(batch.frf), **omega, **names)  # (L, nu, ny, P)
    with pytest.raises(ValueError, match=r"t.mat: frf has shape \(200, 2, 1, 3\).*transposed"):
        cu.FRFBatch.load(tmp_path / "t.mat")
    # singleton axes dropped by MATLAB are restored: (P, nu, L) for ny = 1
    _mat(tmp_path / "s.mat", frf=batch.frf[:, 0], **omega, **names)
    assert cu.FRFBatch.load(tmp_path / "s.mat").equals(batch)
    # ... unless two axes have the same length: then only the exact layout is accepted
    square = cu.FRFBatch(batch.omega[:3], batch.frf[..., :3])  # P = L = 3
    fields = _mat_fields(square)
    _mat(tmp_path / "q.mat", frf=square.frf[:, 0], omega=square.omega, **fields)
    with pytest.raises(ValueError, match="ambiguous or transposed"):
        cu.FRFBatch.load(tmp_path / "q.mat", frequency_unit="rad/s")


def _uff_bytes(batch, tmp_path, name):
    path = tmp_path / name
    batch.save(path)
    return path.read_bytes()


def test_uff_truncated_or_duplicated_is_refused(tmp_path, batch):
    """A UFF file missing or repeating records never loads a subset (item 6)."""
    pytest.importorskip("pyuff")
    data = _uff_bytes(batch, tmp_path, "full.uff")
    (tmp_path / "cut.uff").write_bytes(data[: int(0.7 * len(data))])
    with pytest.raises(ValueError, match=r"cut.uff: UFF file is incomplete.*4 of 6 records"):
        cu.FRFBatch.load(tmp_path / "cut.uff")
    (tmp_path / "twice.uff").write_bytes(data + data)
    with pytest.raises(ValueError, match=r"records 1 and 7 are both .*drive0/y/vcm"):
        cu.FRFBatch.load(tmp_path / "twice.uff")


def test_every_written_format_stores_its_unit(tmp_path, batch):
    """Frequencies stored in Hz never load as rad/s unnoticed (item 7)."""
    import scipy.io

    for suffix in (".npz", ".mat", ".csv"):
        batch.save(tmp_path / f"b{suffix}")
        back = cu.FRFBatch.load(tmp_path / f"b{suffix}", require_unit=True)
        np.testing.assert_array_equal(back.omega, batch.omega)
    assert str(np.load(tmp_path / "b.npz")["omega_unit"]) == "rad/s"
    assert scipy.io.loadmat(tmp_path / "b.mat")["omega_unit"][0] == "rad/s"
    with pytest.raises(ValueError, match="stores its frequencies in rad/s, but frequency_unit"):
        cu.FRFBatch.load(tmp_path / "b.npz", frequency_unit="Hz")


def test_unitless_file_in_hz(tmp_path, batch):
    """A hand-written npz with a round Hz grid: warned, refused or converted (item 7)."""
    f_hz = np.linspace(100.0, 20000.0, batch.n_freq)
    np.savez(
        tmp_path / "hz.npz",
        omega=f_hz,
        frf=batch.frf,
        inputs=np.array(batch.inputs),
        outputs=np.array(batch.outputs),
        plants=np.array(batch.plants),
    )
    with pytest.warns(UserWarning, match="looks like Hz; pass frequency_unit='Hz'"):
        cu.FRFBatch.load(tmp_path / "hz.npz")
    with pytest.raises(ValueError, match="does not store the unit.*--frequency-unit"):
        cu.FRFBatch.load(tmp_path / "hz.npz", require_unit=True)
    back = cu.FRFBatch.load(tmp_path / "hz.npz", frequency_unit="Hz", require_unit=True)
    np.testing.assert_allclose(back.freq_hz, f_hz, rtol=1e-15)
    # a grid set up in Hz and stored in rad/s is not taken for Hz
    from ctrl_uncertain.data.formats import looks_like_hz

    assert looks_like_hz(f_hz) and not looks_like_hz(2 * np.pi * f_hz)


def test_complex_or_2d_omega_is_refused(tmp_path, batch):
    """No silently dropped imaginary parts, no flattened grids (item 8)."""
    frf = batch.frf[..., :4]
    with pytest.raises(ValueError, match="omega: frequencies must be real"):
        cu.FRFBatch(batch.omega[:4] + 1j, frf)
    with pytest.raises(ValueError, match=r"omega: expected a 1-d array.*\(2, 2\)"):
        cu.FRFBatch(batch.omega[:4].reshape(2, 2), frf)
    names = {k: np.array(getattr(batch, k)) for k in ("inputs", "outputs", "plants")}
    np.savez(tmp_path / "c.npz", omega=batch.omega[:4] + 0.5j, frf=frf, **names)
    with pytest.raises(ValueError, match="c.npz: omega is complex"):
        cu.FRFBatch.load(tmp_path / "c.npz", frequency_unit="rad/s")
    np.savez(tmp_path / "m.npz", omega=batch.omega[:4].reshape(2, 2), frf=frf, **names)
    with pytest.raises(ValueError, match=r"m.npz: omega has shape \(2, 2\)"):
        cu.FRFBatch.load(tmp_path / "m.npz", frequency_unit="rad/s")


def _v73(path):
    header = b"MATLAB 7.3 MAT-file, Platform: GLNXA64, Created on: Mon Jan  1 00:00:00 2024 "
    header = header.ljust(116, b" ") + b"\x00" * 8 + b"\x00\x02" + b"IM"
    path.write_bytes(header.ljust(512, b"\x00") + b"\x89HDF\r\n\x1a\n" + b"\x00" * 200)


@pytest.mark.parametrize(
    ("name", "make", "match"),
    [
        ("e.mat", lambda p, b: p.write_bytes(b""), "e.mat: the file is empty"),
        ("v73.mat", lambda p, b: _v73(p), r"v7.3 \(HDF5\) files are not supported: save with -v7"),
        ("a.npz", lambda p, b: np.save(p.with_suffix(".npy"), np.zeros(3)), "single NumPy array"),
        (
            "r.npz",
            lambda p, b: p.write_bytes(np.random.default_rng(0).bytes(3000)),
            "r.npz: is not an npz archive",
        ),
        (
            "pickled.npz",
            lambda p, b: np.savez(p, omega=b.omega, frf=np.array([{"x": 1}], dtype=object)),
            "field 'frf' holds Python objects \\(pickle\\), which are never loaded",
        ),
        (
            "tag.mat",
            lambda p, b: _mat(p, format=np.empty((0,), dtype=object), omega=b.omega),
            "unexpected format tag ''",
        ),
    ],
)
def test_loader_failures_are_one_line_errors(tmp_path, batch, name, make, match):
    """Each used to escape as a raw IndexError/TypeError/MatReadError/... (item 12)."""
    path = tmp_path / name
    make(path, batch)
    if name == "a.npz":
        path.with_suffix(".npy").rename(path)
    with pytest.raises(ValueError, match=match) as info:
        cu.FRFBatch.load(path)
    assert "allow_pickle" not in str(info.value) and "\n" not in str(info.value)


def test_corrupt_compressed_and_truncated_mat(tmp_path, batch):
    batch.save(tmp_path / "b.mat")
    data = bytearray((tmp_path / "b.mat").read_bytes())
    (tmp_path / "cut.mat").write_bytes(bytes(data[: len(data) // 2]))
    for k in range(400, len(data), 97):
        data[k] ^= 0x5A
    (tmp_path / "flip.mat").write_bytes(bytes(data))
    for name in ("cut.mat", "flip.mat"):
        with pytest.raises(ValueError, match=rf"{name}: corrupt or unreadable mat file"):
            cu.FRFBatch.load(tmp_path / name)


def test_decompression_bomb_is_refused_before_loading(tmp_path, monkeypatch):
    """Memory is estimated from the headers, before anything is read (item 19)."""
    import zipfile

    path = tmp_path / "bomb.npz"
    with zipfile.ZipFile(path, "w", zipfile.ZIP_DEFLATED) as archive:
        with archive.open("frf.npy", "w") as member:
            header = {"descr": "<c16", "fortran_order": False, "shape": (10**11,)}
            np.lib.format.write_array_header_1_0(member, header)
            member.write(b"\x00" * 1000)
    with pytest.raises(ValueError, match=r"bomb.npz: the arrays of the file: needs about 1.6 TB"):
        cu.FRFBatch.load(path)
    # .mat and .csv: the estimate comes before scipy or the parser allocate
    import scipy.io

    b = cu.FRFBatch(np.arange(1.0, 101.0), np.ones((2, 1, 1, 100)))
    b.save(tmp_path / "b.mat")
    b.save(tmp_path / "b.csv")
    monkeypatch.setattr("ctrl_uncertain._resources.available_memory", lambda: 1000)
    monkeypatch.setattr(scipy.io, "loadmat", lambda *a, **k: pytest.fail("loadmat called"))
    with pytest.raises(ValueError, match=r"b.mat: the variables of the file: needs about"):
        cu.FRFBatch.load(tmp_path / "b.mat")
    with pytest.raises(ValueError, match=r"b.csv: parsing the CSV file: needs about .* only 1 kB"):
        cu.FRFBatch.load(tmp_path / "b.csv")


def test_csv_from_excel_and_messy_files(tmp_path, batch):
    """A UTF-8 BOM and spaces around names load; errors name row, line and column (item 20)."""
    batch.save(tmp_path / "b.csv")
    text = (tmp_path / "b.csv").read_text(encoding="utf-8")
    (tmp_path / "bom.csv").write_bytes(b"\xef\xbb\xbf" + text.encode("utf-8"))
    assert cu.FRFBatch.load(tmp_path / "bom.csv").equals(batch)
    header, rest = text.split("\n", 1)
    spaced = header.replace("drive0|y|vcm|re", "drive0 | y |vcm|re")
    (tmp_path / "space.csv").write_text(spaced + "\n" + rest, encoding="utf-8")
    assert cu.FRFBatch.load(tmp_path / "space.csv").equals(batch)
    lines = text.splitlines()
    lines[5] = ",".join(lines[5].split(",")[:-2])  # a truncated row
    (tmp_path / "ragged.csv").write_text("\n".join(lines) + "\n", encoding="utf-8")
    with pytest.raises(ValueError, match=r"CSV row 5 \(line 6\) has 11 values, but the header"):
        cu.FRFBatch.load(tmp_path / "ragged.csv")
    (tmp_path / "typo.csv").write_text(
        header.replace("drive1|y|vcm|im", "drive1|y|vcn|im") + "\n" + rest, encoding="utf-8"
    )
    with pytest.raises(ValueError, match=r"column 6 'drive1\|y\|vcm\|re' has no matching"):
        cu.FRFBatch.load(tmp_path / "typo.csv")
    (tmp_path / "latin1.csv").write_bytes(text.replace("drive0", "lecteur-é").encode("latin-1"))
    with pytest.raises(ValueError, match="latin1.csv: not a UTF-8 text file.*CSV UTF-8"):
        cu.FRFBatch.load(tmp_path / "latin1.csv")


def test_files_are_utf8_whatever_the_locale(tmp_path, batch):
    """Writers and readers do not depend on the locale's encoding (item 20)."""
    import subprocess
    import sys

    named = cu.FRFBatch(
        batch.omega, batch.frf, batch.inputs, batch.outputs, ["Laufwerk-ä", "drive-ø", "ドラ"]
    )
    script = (
        "import sys, ctrl_uncertain as cu\n"
        "b = cu.FRFBatch.load(sys.argv[1] + '/in.csv')\n"
        "b.save(sys.argv[1] + '/out.csv')\n"
        "print(b.plants == ('Laufwerk-\\u00e4', 'drive-\\u00f8', '\\u30c9\\u30e9'))\n"
    )
    named.save(tmp_path / "in.csv")
    env = {**os.environ, "LC_ALL": "C", "LANG": "C", "PYTHONUTF8": "0"}
    env["PYTHONIOENCODING"] = "utf-8"
    env["PYTHONPATH"] = str(Path(cu.__file__).resolve().parents[1])  # this package
    proc = subprocess.run(
        [sys.executable, "-c", script, str(tmp_path)],
        env=env,
        cwd=tmp_path,
        capture_output=True,
        text=True,
        encoding="utf-8",
        timeout=120,
    )
    assert proc.stdout.strip() == "True", proc.stderr
    assert cu.FRFBatch.load(tmp_path / "out.csv").equals(named)
