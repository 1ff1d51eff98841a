"""Clouds at the intermediate times jΔ/N of one control horizon (RAS-MPC, SPEC §7).

RAS-MPC closes the loop N times inside Δ. At the j-th intermediate sample it needs what
the vehicle can still do in the time left: the attainable set A(τ) for τ = jΔ/N. Those
sets are read off the Δ cloud's own paths: the state at time τ of a stored control
sequence is a point of A(τ), and two sequences with the same controls over [0, τ) reach the
same point. So the cloud at τ is the set of distinct control prefixes over [0, τ), each
with the path sample at τ; nothing is integrated again.

Stored per intermediate time (artifact v2, ``/clouds/main_t<j>of<N>``; docs/artifact_schema.md):

- ``controls (N_j, k_j, m)``: the prefix at the path's sample resolution (one control per
  path sample, k_j = j (S − 1) / N samples up to τ), so ``segments`` = k_j and the schema's
  "S − 1 = segments × substeps" holds with one substep;
- ``points (P, N_j, n)``, ``paths (P, N_j, k_j + 1, n)``: the Δ cloud's path samples;
- ``cost (P, N_j)``: the running cost up to τ (exact for a cost of the controls and time,
  the SE(2) models' case; prorated in time otherwise: asmpc.online.entry.path_running_cost);
- ``margin (P, N_j)``: each point's distance to the boundary of A(τ), computed by the
  same rule as the Δ cloud's (asmpc/offline/margins.py).

The prefixes come from the merged Δ cloud (its ε-net), so A(τ) holds the prefixes of the
sequences the net kept. Numpy only.
"""

from __future__ import annotations

import json

import numpy as np


def intermediate_name(j: int, n: int, base: str = "main") -> str:
    """The manifest name of the cloud at time jΔ/n."""
    return f"{base}_t{j}of{n}"


def prefix_cloud(points_paths: np.ndarray, controls: np.ndarray, cost: np.ndarray, k: int,
                 running_cost_json: str, segment_s: float):
    """The cloud at path sample ``k`` (0 < k < S − 1) of a Δ cloud.

    ``points_paths`` (P, N, S, n) paths, ``controls`` (N, K, m), ``cost`` (P, N) totals over Δ.
    Returns (points (P, N_k, n), controls (N_k, k, m), cost (P, N_k), paths (P, N_k, k + 1, n),
    index (N_k,) of the first Δ-cloud point with each prefix)."""
    from asmpc.online.entry import path_running_cost
    P, N, S, n = points_paths.shape
    K = controls.shape[1]
    sub = (S - 1) // K
    if not 0 < k < S - 1:
        raise ValueError(f"sample {k}: expected 0 < k < {S - 1}")
    seq = controls[:, [s // sub for s in range(k)], :]                  # (N, k, m): per path sample
    _, first = np.unique(seq.reshape(N, -1), axis=0, return_index=True)
    first = np.sort(first)
    cum = np.stack([path_running_cost(controls, running_cost_json, segment_s, S, cost[p])[:, k]
                    for p in range(P)])                                  # (P, N)
    return (np.ascontiguousarray(points_paths[:, first, k, :]), np.ascontiguousarray(seq[first]),
            np.ascontiguousarray(cum[:, first]), np.ascontiguousarray(points_paths[:, first, :k + 1, :]), first)


def running_cost_json(cost) -> str:
    """The JSON of a QuadraticRunningCost (time, state, control weights)."""
    return json.dumps({"time": float(cost.time), "state": [float(x) for x in cost.state],
                       "control": [float(x) for x in cost.control]})
