"""Artifact round trip and refusal of anything that cannot be trusted."""

import shutil
import subprocess
import sys

import h5py
import numpy as np
import pytest

from asmpc.artifacts_schema import SCHEMA_VERSION, ArtifactError, read_artifact, seal_file
from asmpc.artifacts_schema.layout import required_datasets
from asmpc.online import load_tables
from tests.conftest import EXAMPLES


def test_round_trip_preserves_every_table(small_build, small_config):
    t = load_tables(small_build.path)
    np.testing.assert_array_equal(t.V, small_build.value.V)
    np.testing.assert_array_equal(t.cloud_points, small_build.cloud.points)
    np.testing.assert_array_equal(t.cloud_controls, small_build.cloud.controls)
    np.testing.assert_array_equal(t.cloud_cost, small_build.cloud.cost)
    np.testing.assert_array_equal(t.cloud_paths, small_build.cloud.paths)
    assert t.grid == small_config.value.grid
    a = t.attrs
    assert a["/"]["schema_version"] == SCHEMA_VERSION
    assert a["/"]["config_toml"] == small_config.text
    assert a["/"]["config_sha256"] == small_config.sha256
    assert a["/clouds/main"]["hausdorff_estimate"] == pytest.approx(small_build.hausdorff_estimate)
    assert a["/build"]["seconds"] > 0 and a["/values/main"]["iterations"] == small_build.value.iterations
    assert t.manifest["clouds"]["main"]["slices"] == 1 and t.cloud.n_slices == 1
    with h5py.File(small_build.path) as f:
        for d in required_datasets(t.manifest):
            assert "sha256" in f[d].attrs and "units" in f[d].attrs


def _copy(src, tmp_path, name="t.h5"):
    dst = tmp_path / name
    shutil.copy(src, dst)
    return dst


def test_one_flipped_byte_in_a_dataset_is_refused(small_build, tmp_path):
    dst = _copy(small_build.path, tmp_path)
    with h5py.File(dst) as f:
        off = f["/values/main/V"].id.get_offset() + 8 * 17 + 3
    with open(dst, "r+b") as fh:
        fh.seek(off)
        b = fh.read(1)
        fh.seek(off)
        fh.write(bytes([b[0] ^ 0x01]))
    with pytest.raises(ArtifactError) as e:
        load_tables(dst)
    assert e.value.check == "file_digest" and str(dst) in str(e.value)     # hashlib, before HDF5
    seal_file(dst)                      # re-sealed (no secret needed): the dataset's own digest still refuses
    with pytest.raises(ArtifactError) as e:
        load_tables(dst)
    assert e.value.check == "digest" and "/values/main/V" in str(e.value) and str(dst) in str(e.value)


def test_truncated_file_is_refused(small_build, tmp_path):
    dst = _copy(small_build.path, tmp_path)
    data = dst.read_bytes()
    dst.write_bytes(data[: len(data) // 2])
    with pytest.raises(ArtifactError) as e:
        load_tables(dst)
    assert e.value.check == "file_digest" and "truncated" in str(e.value) and str(dst) in str(e.value)


def test_wrong_schema_version_is_refused(small_build, tmp_path):
    dst = _copy(small_build.path, tmp_path)
    with h5py.File(dst, "r+") as f:
        f.attrs["schema_version"] = SCHEMA_VERSION + 1
    seal_file(dst)
    with pytest.raises(ArtifactError, match=r"schema_version is 3: written by a newer asmpc: upgrade asmpc to "
                                            r"read it \(this runtime reads schema 2\)") as e:
        load_tables(dst)
    assert e.value.check == "schema_version"


def test_tampered_attribute_is_refused(small_build, tmp_path):
    dst = _copy(small_build.path, tmp_path)
    with h5py.File(dst, "r+") as f:
        f["/values/main"].attrs["dt_s"] = 0.5
    seal_file(dst)
    with pytest.raises(ArtifactError, match="attributes do not match"):
        read_artifact(dst)


def test_missing_file_and_non_hdf5_are_refused(tmp_path):
    with pytest.raises(ArtifactError, match="no such file"):
        load_tables(tmp_path / "nope.h5")
    junk = tmp_path / "junk.h5"
    junk.write_text("not hdf5")
    with pytest.raises(ArtifactError, match="seal header"):
        load_tables(junk)


def test_atomic_write_leaves_no_partial_file(small_config, tmp_path, monkeypatch):
    """A build interrupted while writing leaves neither the target nor a temporary file."""
    import asmpc.artifacts_schema.io as io
    out = tmp_path / "out.h5"

    def boom(arr):
        raise KeyboardInterrupt
    monkeypatch.setattr(io, "dataset_digest", boom)
    with pytest.raises(KeyboardInterrupt):
        io.write_artifact(out, {"/values/main/V": np.zeros(3)}, {"/": {}})
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("damage", ["flip", "truncate", "version"])
def test_asmpc_run_exits_2_on_an_unusable_artifact(small_build, tmp_path, damage):
    dst = _copy(small_build.path, tmp_path)
    if damage == "flip":
        with h5py.File(dst) as f:
            off = f["/clouds/main/cost"].id.get_offset()
        raw = bytearray(dst.read_bytes())
        raw[off] ^= 0xFF
        dst.write_bytes(bytes(raw))
    elif damage == "truncate":
        dst.write_bytes(dst.read_bytes()[:1000])
    else:
        with h5py.File(dst, "r+") as f:
            f.attrs["schema_version"] = 99
    cfg = tmp_path / "small.toml"
    cfg.write_text(load_tables(small_build.path).attrs["/"]["config_toml"])
    r = subprocess.run([sys.executable, "-m", "asmpc.cli", "run", str(cfg), "--scenario",
                        str(EXAMPLES / "thesis_5_6_2.toml"), "--tables", str(dst)], capture_output=True, text=True)
    assert r.returncode == 2, r.stderr
    assert "refused" in r.stderr and str(dst) in r.stderr
