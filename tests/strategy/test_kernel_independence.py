"""The strategy fit does not depend on the floating-point path: exact K-means, its tie rule, and the
same decisions under other OpenBLAS kernels and thread counts (fits in subprocesses)."""

from __future__ import annotations

import json
import os
import platform
import subprocess
import sys

import numpy as np
import pytest

from mesh.strategy.artefacts import load_result
from mesh.strategy.exact_kmeans import integer_grid, lloyd, partition_inertia
from mesh.strategy.verify import close

# train/asymmetric_advantages: 9 teams; with scikit-learn's floating-point K-means its grid differed
# between the SkylakeX and Haswell kernels (tied teams went to different clusters).
FIT = """
import json
from threadpoolctl import threadpool_info
from mesh.strategy.verify import refit
r = refit("asymmetric_advantages", "train", stability=False)
arch = sorted({i["architecture"] for i in threadpool_info() if i.get("architecture")})
print(json.dumps({"arch": arch, "hmm": r["hmm"], **{k: r[k] for k in (
    "n_hidden", "k", "silhouette", "sizes", "assignments", "holdout_assignments", "grid", "representations")}}))
"""
SETUPS = {  # kernels every x86-64 CPU with AVX2 admits
    "Haswell, 2 threads": {"OPENBLAS_CORETYPE": "Haswell", "OPENBLAS_NUM_THREADS": "2"},
    "Sandybridge, 1 thread": {"OPENBLAS_CORETYPE": "Sandybridge", "OPENBLAS_NUM_THREADS": "1"},
}


def _fit(env: dict) -> dict:
    done = subprocess.run([sys.executable, "-c", FIT], env={**os.environ, **env}, capture_output=True, text=True,
                          timeout=600)
    assert done.returncode == 0, done.stderr[-2000:]
    return json.loads(done.stdout.strip().splitlines()[-1])


@pytest.mark.skipif(platform.machine() not in ("x86_64", "AMD64"), reason="OPENBLAS_CORETYPE names x86 kernels")
def test_same_decisions_under_other_blas_kernels_and_thread_counts():
    fits = {name: _fit(env) for name, env in SETUPS.items()}
    kernels = {name: tuple(fit.pop("arch")) for name, fit in fits.items()}
    if len(set(kernels.values())) < 2:
        pytest.skip(f"this numpy's BLAS does not switch kernels with OPENBLAS_CORETYPE: {kernels}")
    first, *others = fits.values()
    for name, fit in zip(list(fits)[1:], others, strict=True):
        assert fit == first, name
    committed = load_result("asymmetric_advantages", "train")
    for key in ("n_hidden", "k", "sizes", "assignments", "holdout_assignments"):
        assert first[key] == committed[key], key
    assert close(first["silhouette"], committed["silhouette"], 2e-6)


def test_an_exact_tie_goes_where_the_objective_is_lower():
    """Point 4 is exactly as far from the start 0 as from the start 8; joining 8 ends at inertia 8.5,
    joining 0 (the lower index, where a lowest-index rule sends it) at 8.67."""
    x = np.array([[0], [1], [4], [8]])
    labels = lloyd(x, np.array([0, 3]))
    assert labels.tolist() == [0, 0, 1, 1]
    assert partition_inertia(x, labels) == 8.5 < partition_inertia(x, np.array([0, 0, 0, 1]))
    # followed only one path (max_paths=1), the tie goes to the lowest index
    assert lloyd(x, np.array([0, 3]), max_paths=1).tolist() == [0, 0, 0, 1]


def test_integer_grid_keeps_integers_and_scales_fractions():
    assert integer_grid(np.array([[1.0, 2.0]])).tolist() == [[1, 2]]
    assert integer_grid(np.array([[0.5, 0.25]])).tolist() == [[2**19, 2**18]]


def test_score_tolerance_compares_numbers_only():
    assert close({"a": [0.1, None, 3]}, {"a": [0.1000015, None, 3]}, 2e-6)
    assert not close({"a": [0.1, None]}, {"a": [0.1, 0.0]}, 2e-6)
    assert not close([0.1], [0.100003], 2e-6)
